"""The fault matrix (issue 11 item 6): every fault class on every instrument of the pull-off
and harmonic benches, through the whole session. Each case checks, from the run file and from
the simulator's own state: the run failed naming the instrument; data before the fault is
kept; nothing moves or outputs afterwards; the fault was noticed within its bound."""
import math

import pytest

from capillab.analysis.runfile import read_run
from capillab.daq.fault_drill import drill

KINDS = ["drop", "garble", "delay", "close", "stall", "nan", "nan-repeat", "out-of-range", "slow"]
#: wire-only kinds (issue 24): a reply cut short (parseable, another value), cut at its
#: terminator, and sent twice; the in-process camera and input card have no bytes to cut
WIRE_KINDS = ["truncate", "truncate-terminator", "duplicate"]
#: faults after which completing is right: a late reply within its timeout, and a dropped or
#: late camera frame (the next frame is used; the camera is not on a motion path).
#: docs/faults.md says why for each.
TOLERATED = {("fgen", "slow"), ("daq", "slow"), ("camera", "slow"), ("camera", "drop"),
             ("camera", "delay"), ("stage", "slow"), ("beam_sensor", "slow")}
MAX_SAMPLE_GAP = 0.5          # the simulated pull-off bench's [protocol] value
READ_TIMEOUT = 0.5            # PI link timeout (pi_gcs.py spec); LK-G's is 1 s


def _spec(kind: str, after: str) -> str:
    if kind == "nan-repeat":
        return f"nan@after={after},repeat"
    if kind == "slow":
        return f"slow@after={after},by=150ms"     # one reply late, within every timeout
    if kind == "truncate-terminator":
        return f"truncate@after={after},keep=-1"
    return f"{kind}@after={after}"


def _run(protocol, inst, kind, tmp_path, after, overrides):
    d = drill(protocol, inst, _spec(kind, after), overrides, str(tmp_path))
    from capillab.daq.session import Outcome

    return Outcome(d.run_file, d.status, d.reason), d.bench, d.bench.faults[inst]


def _first_failure_time(run) -> float:
    t0 = float(run.attrs["clock_origin_monotonic"])
    times = [e.time for e in run.events if e.kind in ("fault", "interlock")]
    return t0 + min(times)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS + WIRE_KINDS)
@pytest.mark.parametrize("inst", ["stage", "beam_sensor"])
def test_pull_off_fault(inst, kind, tmp_path):
    # at 1.6 s from serving the first approach is under way (the stage is moving down)
    # (the quick retract only shortens the runs that complete: every fault fires on the approach)
    outcome, bench, inj = _run("pull-off", inst, kind, tmp_path, "1.6s",
                               {"cycles": "1", "dwell": "0.05 s", "retract_speed": "300 um/s",
                                "retract_distance": "0.42 mm"})
    assert inj.has_fired(), f"{kind} on {inst} never fired"
    fired = min(e.t for e in inj.fired)
    if (inst, kind) in TOLERATED:
        # 100 ms late replies: the run completes, or, where slow replies add up within one
        # sampling loop past the allowed gap, the watchdog trips (it names the instrument being
        # read at that moment, which need not be the slow one)
        assert outcome.status == "completed" or "sample watchdog" in outcome.reason, outcome.reason
        return
    assert outcome.status == "failed", outcome.reason
    assert inst in outcome.reason, outcome.reason
    run = read_run(outcome.run_file)
    t0 = float(run.attrs["clock_origin_monotonic"])
    before = run.streams["force"].time < fired - t0
    assert before.sum() > 10, "data recorded before the fault is kept"
    # noticed within its bound: the watchdog while moving, else a read timeout and the one
    # retry of an idempotent query
    bound = max(MAX_SAMPLE_GAP, (2 if inst == "stage" else 1) * (READ_TIMEOUT if inst == "stage" else 1.0)) + 0.1
    assert _first_failure_time(run) - fired <= bound + 0.15, (
        f"noticed {(_first_failure_time(run) - fired) * 1e3:.0f} ms after the fault")
    # nothing moves afterwards, and the stage went at most max_blind_travel past the last
    # position it was seen at before the fault
    world, clock = bench.world, bench.clock         # the run's simulated clock, after the run
    p1 = world.stage.position(clock.now())
    clock.sleep(0.2)
    assert world.stage.position(clock.now()) == pytest.approx(p1, abs=1e-9)
    pos = run.streams["stage_position"]
    good = pos.value[pos.time < fired - t0]
    last_seen = good[-1] if len(good) else pos.value[0]
    blind = 20e-6
    assert abs(p1 - last_seen) <= blind + 2e-6, (
        f"stage travelled {abs(p1 - last_seen) * 1e6:.1f} um past the last good sample")
    assert not math.isnan(p1)


HARMONIC = {"frequencies": "20,50,100", "cycles": "5", "min_duration": "0.3", "settle_cycles": "1"}


@pytest.mark.slow
@pytest.mark.parametrize("inst, kind", [(i, k) for i in ["fgen", "daq", "camera"] for k in KINDS]
                         + [("fgen", k) for k in WIRE_KINDS])
def test_harmonic_fault(inst, kind, tmp_path):
    # on the simulated clock the sweep's frequencies start at 0.05, 0.37 and 0.68 s, each with a
    # frame: a fault from 0.8 s hits the last frequency's acquisition, one from 0.3 s its frame
    outcome, bench, inj = _run("harmonic", inst, kind, tmp_path, "0.3s" if inst == "camera" else "0.8s",
                               HARMONIC)
    if not inj.has_fired():
        pytest.fail(f"{kind} on {inst} never fired (status {outcome.status}: {outcome.reason})")
    fired = min(e.t for e in inj.fired)
    run = read_run(outcome.run_file)
    t0 = float(run.attrs["clock_origin_monotonic"])
    gen = bench.world.gen
    if (inst, kind) in TOLERATED:
        assert outcome.status == "completed", f"{kind} on {inst}: {outcome.reason}"
        assert gen.output is False
        return
    assert outcome.status == "failed", f"{kind} on {inst}: {outcome.reason}"
    assert inst in outcome.reason, outcome.reason
    assert (run.streams["force"].time < fired - t0).sum() > 10, "data before the fault is kept"
    if gen.output:
        # a generator that no longer listens cannot be switched off: the run must say so
        assert kind in ("stall", "close") and "stop not confirmed" in outcome.reason, outcome.reason
        assert "fgen" in outcome.reason and "may still be moving or outputting" in outcome.reason
    else:
        now = bench.clock.now()
        assert bench.world.stroke(now) == pytest.approx(bench.world.stroke(now + 0.05), abs=1e-12)
    bound = 1.0 + 0.1                   # a generator reply or a block: its 1 s timeout
    assert _first_failure_time(run) - fired <= bound + 0.3, (
        f"noticed {(_first_failure_time(run) - fired) * 1e3:.0f} ms after the fault")
