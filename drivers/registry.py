"""The one driver registry: driver name -> the module attribute holding its ``DriverSpec``.

Adding an instrument is one driver module that declares ``SPEC = DriverSpec(...)`` plus one
line in ``REGISTRY`` (docs/architecture.md has a worked example). Specs are imported lazily,
so a bench file is checked without importing drivers it does not use.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Annotated, Any

from pydantic import BaseModel, field_validator

from capillab.quantities import Quantity, StrictModel

#: stop order: derived drives first (wave drive, piezo), then generators and flow controllers,
#: then stages, then supply valves (a gas line is shut once its controllers were asked for
#: their safe flow, and after the motion, whose stop cannot wait), then inputs
STOP_DRIVE, STOP_GENERATOR, STOP_STAGE, STOP_VALVE, STOP_INPUT = 0, 1, 2, 3, 4


class InstrumentConfig(StrictModel):
    """Keys every ``[instruments.NAME]`` table may have."""

    driver: str


class LinkConfig(InstrumentConfig):
    """An instrument reached over a transport URL (serial://, socket://, tcp://, visa://);
    the URL is checked (scheme, query keys, serial settings) without opening anything."""

    url: str
    timeout: Annotated[float, Quantity("s", gt=0, le=60)] = 1.0

    @field_validator("url")
    @classmethod
    def _url(cls, url: str) -> str:
        from .transport import parse_url

        parse_url(url)
        return url


@dataclass(frozen=True)
class DriverSpec:
    """What a driver module declares about itself.

    ``build(config, name, deps, env)`` returns the connected instrument; ``deps`` maps the
    config fields listed in ``depends_on`` to the already opened instruments they name, and
    ``env`` carries what only the application knows (``in_process`` simulated instruments).

    ``ratings(config, ratings_of)``, when given, returns what the instrument can do, read from
    its config and model tables without opening it: ``{"velocity": (m/s, source)}`` for a
    stage, ``{"force": (N, source)}`` for a force sensor, ``{"range": (m, source)}`` for a
    displacement sensor; ``ratings_of(name)`` gives another instrument's (a dependency's).
    Protocol settings are bounded by them before anything opens (daq/settings.py).
    """

    name: str
    config: type[BaseModel]
    build: Callable[..., Any]
    capabilities: tuple[type, ...]
    simulator: str | None = None
    description: str = ""
    depends_on: tuple[str, ...] = ()
    stop_rank: int | None = None
    in_process: bool = False
    extra: dict = field(default_factory=dict)
    ratings: Callable[..., dict] | None = None


REGISTRY: dict[str, str] = {
    "keyence-lkg3000": "keyence_lkg:SPEC_LKG3000",
    "keyence-lkg5000": "keyence_lkg:SPEC_LKG5000",
    "pi-gcs2": "pi_gcs:SPEC",
    "pi-gcs1": "pi_gcs1:SPEC",
    "newport-smc100": "newport_smc:SPEC",
    "pi-wave-drive": "piezo:SPEC_WAVE_DRIVE",
    "piezo": "piezo:SPEC_PIEZO",
    "agilent-33220a": "function_generator:SPEC_33220A",
    "agilent-33500": "function_generator:SPEC_33500",
    "cantilever": "cantilever:SPEC",
    "ft-s270": "analog_sensors:SPEC_FTS270",
    "lc-2440": "analog_sensors:SPEC_LC2440",
    "analog-displacement": "analog_sensors:SPEC_ANALOG_DISPLACEMENT",
    "nidaq": "voltage_input:SPEC_NIDAQ",
    "scpi-dmm": "voltage_input:SPEC_DMM",
    "simulated-ai": "in_process:SPEC_AI",
    "opencv-camera": "camera:SPEC_OPENCV",
    "folder-camera": "camera:SPEC_FOLDER",
    "simulated-camera": "in_process:SPEC_CAMERA",
    "simulated-world": "in_process:SPEC_WORLD",
    "vaisala-hmt330": "vaisala_hmt:SPEC",
    "alicat-mc": "alicat:SPEC",
    "numato-relay": "numato_relay:SPEC",
    "optical-lever": "optical_lever:SPEC",
    "microphone": "microphone:SPEC",
    "mettler-sics": "mettler_sics:SPEC",
}


def driver_names() -> list[str]:
    return list(REGISTRY)


def spec(driver: str) -> DriverSpec:
    """The spec of ``driver``; KeyError when no such driver is registered."""
    module, attr = REGISTRY[driver].split(":")
    return getattr(importlib.import_module(f"capillab.drivers.{module}"), attr)
