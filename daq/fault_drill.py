"""Fault drills: run a protocol on the simulated bench with a fault armed on one instrument,
and measure how the rest of the system met it (issue 11): the outcome, how long after the
fault fired the run noticed it, and how far the stage went past the last position seen before
the fault. The test matrix and ``benchmarks/faults.py`` (docs/faults.md) both use it; an
operator can rehearse with it too."""
from __future__ import annotations

import math
from dataclasses import dataclass

from capillab import clock

from .session import RunRequest, execute, prepare


@dataclass
class Drill:
    protocol: str
    instrument: str
    spec: str
    status: str
    reason: str
    fired: float | None            # clock time of the first firing, None if it never fired
    noticed: float | None          # clock time of the run's first fault/interlock event
    travel: float | None           # m the stage went past its last position seen before the fault
    samples_before: int            # samples of the first stream recorded before the fault
    run_file: str
    bench: object = None

    @property
    def detection(self) -> float | None:
        if self.fired is None or self.noticed is None:
            return None
        return self.noticed - self.fired


def drill(protocol: str, instrument: str, spec: str, overrides: dict, out_dir: str) -> Drill:
    from capillab.analysis.runfile import read_run

    req = RunRequest(protocol, sim=True, overrides=overrides, out_dir=out_dir,
                     faults={instrument: spec}, analyze=False)
    prepared = prepare(req)
    bench = prepared.sim_bench
    outcome = execute(prepared)
    inj = bench.faults[instrument]
    fired = min((e.t for e in inj.fired), default=None)
    run = read_run(outcome.run_file)
    t0 = float(run.attrs["clock_origin_monotonic"])
    times = [e.time for e in run.events if e.kind in ("fault", "interlock")]
    noticed = t0 + min(times) if times else None
    first = next(iter(run.streams.values()), None)
    before = 0 if first is None or fired is None else int((first.time < fired - t0).sum())
    travel = None
    from capillab.simulators.world import PullOffWorld

    if isinstance(bench.world, PullOffWorld) and "stage_position" in run.streams and fired is not None:
        stage = bench.world.stage
        pos = run.streams["stage_position"]
        seen = pos.value[pos.time < fired - t0]
        last = seen[-1] if len(seen) else (pos.value[0] if len(pos.value) else math.nan)
        # the bench's own clock: the simulated one ends with the run, and still tells its time
        now = bench.clock.now() if bench.clock is not None else clock.now()
        travel = abs(stage.position(now) - last)
    return Drill(protocol, instrument, spec, outcome.status, outcome.reason, fired, noticed,
                 travel, before, str(outcome.run_file), bench)
