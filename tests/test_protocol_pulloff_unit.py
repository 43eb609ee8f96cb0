"""Pull-off's sequence on fakes: bounded moves, contact detection, invalid readings."""
import math

import pytest
from fakes import FakeForce, FakeStage, fake_context

from capillab.daq.errors import RunFailed
from capillab.daq.settings import resolve_settings
from capillab.protocols.pull_off import PullOff

pytestmark = pytest.mark.usefixtures("simulated_time")


def settings(**over):
    base = {"approach_start": 2e-3, "approach_limit": 1e-3, "cycles": 1, "dwell": 0.0,
            "tare": False, "approach_speed": 1e-3, "retract_speed": 1e-3, "travel_speed": 1e-3,
            "retract_distance": 0.3e-3}
    base.update(over)
    return resolve_settings(PullOff.SETTINGS, base)


def bridge_law(contact=1.5e-3):
    """Attractive bridge within 100 um above contact, then a stiff contact below it."""
    def law(z):
        if z < contact:
            return 1e3 * (contact - z) - 100e-6
        if z < contact + 100e-6:
            return -100e-6
        return 0.0
    return law


def test_pulloff_cycle_on_fakes_never_commands_beyond_the_blind_travel():
    stage = FakeStage(position=2e-3)
    force = FakeForce(stage, bridge_law())
    ctx = fake_context(settings(), stage=stage, force=force)
    proto = PullOff(ctx.settings)
    ctx.protocol = proto
    proto.run(ctx)
    kinds = ctx.recorder.kinds()
    assert kinds.count("contact") == 1 and kinds.count("rupture") == 1
    # every commanded target lies within max_blind_travel of a position the protocol had seen
    seen = [p for _, p in ctx.recorder.samples["stage_position"]]
    blind = ctx.settings["max_blind_travel"]
    for target in stage.moves:
        assert min(abs(target - p) for p in seen + [2e-3]) <= blind + 1e-12


def test_nan_force_is_a_fault_that_stops_the_stage():
    stage = FakeStage(position=2e-3)
    calls = {"n": 0}

    def law(z):
        calls["n"] += 1
        return math.nan if calls["n"] > 20 else 0.0

    ctx = fake_context(settings(), stage=stage, force=FakeForce(stage, law))
    proto = PullOff(ctx.settings)
    ctx.protocol = proto
    with pytest.raises(RunFailed, match="invalid sample: force from force is nan"):
        proto.run(ctx)
    assert stage.stopped
    assert "stop" in ctx.recorder.kinds()


def test_no_contact_fails_at_the_limit_and_not_before():
    # the fake stage moves per query, not in time: unpaced sampling keeps its 1 mm within the
    # approach's timeout (twice the travel time at the approach speed, plus 5 s)
    stage = FakeStage(position=2e-3)
    ctx = fake_context(settings(sample_period=0.0), stage=stage, force=FakeForce(stage, lambda z: 0.0))
    proto = PullOff(ctx.settings)
    ctx.protocol = proto
    with pytest.raises(RunFailed, match="no contact down to the approach limit"):
        proto.run(ctx)
    assert stage.pos == pytest.approx(1e-3)


def test_an_approach_that_never_arrives_times_out_and_halts():
    """A stage that creeps (the fake moves 1 um per query, 10 ms apart: 0.1 mm/s for an
    approach at 1 mm/s) fails on the approach's timeout, naming the stage, and is halted."""
    stage = FakeStage(position=2e-3)
    ctx = fake_context(settings(), stage=stage, force=FakeForce(stage, lambda z: 0.0))
    proto = PullOff(ctx.settings)
    ctx.protocol = proto
    with pytest.raises(RunFailed, match="not done within 7 s"):
        proto.run(ctx)
    assert stage.target == stage.pos and stage.pos > 1e-3
