"""Simulated runs made once per test session and shared by every test (and every xdist worker)
that asks for the same protocol, seed and settings.

The seeds table (tests/test_scores_table.py) and the every-protocol file checks
(tests/test_nexus_protocols.py) need the same short runs; a run is a few seconds of CPU, so
making each once is most of what those files cost. The first test to ask makes the run under an
exclusive lock on a file in the session's shared temporary directory; the others wait on the
lock, then read the outcome it left beside the run file. Tests only read the shared files.
"""
from __future__ import annotations

import fcntl
import hashlib
import importlib.util
import json
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path


def scores_module():
    """benchmarks/scores.py (its LIGHT settings are the short runs the seeds table scores)."""
    if "scores" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "scores", Path(__file__).parents[1] / "benchmarks" / "scores.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["scores"] = module          # its dataclasses look their module up
        spec.loader.exec_module(module)
    return sys.modules["scores"]


@dataclass(frozen=True)
class SharedRun:
    run_file: str
    status: str
    reason: str
    analysis: dict | None
    analysis_error: str | None
    # the settings the run's own analysis read (tests/test_analysis_settings.py checks that
    # each protocol declares them), noted as it ran: no second analysis to find them
    settings_read: list[str] | None = None


class SettingsReads(dict):
    """A run's settings, noting in ``into`` every key read (a copy by ``dict(...)`` or
    ``{**...}`` would escape it: no analysis here copies them)."""

    def __init__(self, value: dict, into: set):
        super().__init__(value)
        self.into = into

    def __getitem__(self, key):
        self.into.add(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self.into.add(key)
        return super().get(key, default)

    def __contains__(self, key):
        self.into.add(key)
        return super().__contains__(key)


def shared_dir(tmp_path_factory) -> Path:
    """The session's directory that every worker sees: xdist gives each worker its own base
    temporary directory inside the session's one."""
    base = Path(tmp_path_factory.getbasetemp())
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    d = base / "shared-runs"
    d.mkdir(exist_ok=True)
    return d


def _key(protocol: str, seed: int, overrides: dict) -> str:
    text = json.dumps([protocol, seed, sorted((k, str(v)) for k, v in overrides.items())])
    return f"{protocol}-{seed}-{hashlib.sha1(text.encode()).hexdigest()[:10]}"


def shared_runs(tmp_path_factory, protocol: str, seeds: list[int], overrides: dict) -> dict[int, SharedRun]:
    """``shared_run`` for several seeds, the ones no other worker is making first: a worker
    waits on another's run only when nothing else is left to do."""
    runs: dict[int, SharedRun] = {}
    for seed in seeds:
        run = shared_run(tmp_path_factory, protocol, seed, overrides, wait=False)
        if run is not None:
            runs[seed] = run
    for seed in seeds:
        if seed not in runs:
            runs[seed] = shared_run(tmp_path_factory, protocol, seed, overrides)
    return {seed: runs[seed] for seed in seeds}


def shared_run(tmp_path_factory, protocol: str, seed: int, overrides: dict, wait: bool = True) -> SharedRun | None:
    """The run of ``protocol`` with ``seed`` and ``overrides`` on its simulated bench, made by
    the first test of the session that asks for it; None, without ``wait``, while another
    worker is making it."""
    d = shared_dir(tmp_path_factory)
    key = _key(protocol, seed, overrides)
    outcome_file = d / f"{key}.json"
    with open(d / f"{key}.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return None
        try:
            if not outcome_file.exists():
                outcome_file.write_text(json.dumps(asdict(_make(d / key, protocol, seed, overrides))))
            return SharedRun(**json.loads(outcome_file.read_text()))
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _make(out: Path, protocol: str, seed: int, overrides: dict) -> SharedRun:
    from capillab.analysis.runfile import Run
    from capillab.daq.output import clean
    from capillab.daq.session import RunRequest, run_session

    reads: set[str] = set()
    meta = Run.meta

    def noting(self, key, default=None):     # the session's analysis reads its run through this
        value = meta(self, key, default)
        return SettingsReads(value, reads) if key == "settings" and isinstance(value, dict) else value

    Run.meta = noting
    try:
        outcome = run_session(RunRequest(protocol=protocol, sim=True, seed=seed, out_dir=str(out),
                                         assume_yes=True, overrides=dict(overrides)))
    finally:
        Run.meta = meta
    analysis = clean(outcome.analysis) if outcome.analysis is not None else None
    return SharedRun(str(outcome.run_file), outcome.status, outcome.reason or "", analysis,
                     outcome.analysis_error, sorted(reads))
