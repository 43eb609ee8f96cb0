"""Experiment procedures, written against instrument interfaces and the run context.

Each module defines a protocol class with NAME, BENCH (the simulated bench it runs on),
SETTINGS (the schema), ``streams()`` (channel -> units), ``run(ctx)``, ``analyze(run)`` and
``summary(result)``; optionally ``hold``/``idle``/``resume`` for pauses.
"""
from __future__ import annotations

import importlib

PROTOCOLS = {"pull-off": "pull_off", "stream": "stream", "harmonic": "harmonic"}


def load(name: str):
    """The protocol class called ``name``; KeyError if there is none."""
    module = PROTOCOLS[name]
    return importlib.import_module(f"capillab.protocols.{module}").PROTOCOL
