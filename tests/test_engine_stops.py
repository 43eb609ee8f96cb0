"""Stopping by capability (issue 10 item 3): an interlock trip stops every Stoppable, derived
drives first, and each stop is an event; an unconfirmed stop fails the run."""
import time

import pytest

from capillab.daq.engine import RunContext, run_protocol
from capillab.daq.errors import RunFailed
from capillab.daq.instruments import Instruments
from capillab.daq.recorder import RunRecorder
from capillab.drivers.pi_gcs import PIGCS2
from capillab.drivers.transport import open_transport
from capillab.protocols.base import Protocol
from capillab.simulators.bench import SimulatedBench


class _TripAfterWave(Protocol):
    """Starts the wave generator, then records a force beyond the interlock."""

    NAME = "trip-test"
    STREAMS = {"force": "N"}

    def run(self, ctx):
        drive = ctx.role("drive")
        drive.sine(20.0, 10e-6)
        time.sleep(0.1)
        ctx.interlocks.add("force", -1e-3, 1e-3, "test")
        ctx.record("force", ctx.clock(), 5e-3)


def _wave_bench():
    sim = SimulatedBench.start("pi-e709")
    cfg = dict(sim.config)
    url = cfg["instruments"]["pi-e709"]["url"]
    cfg["instruments"] = {"e709": {"driver": "pi-gcs2", "model": "E-709", "url": url},
                          "drive": {"driver": "pi-wave-drive", "controller": "e709"}}
    cfg["roles"] = {"drive": "drive"}
    return sim, cfg, url


def test_interlock_trip_stops_the_wave_generator_and_the_axis(tmp_path):
    sim, cfg, url = _wave_bench()
    try:
        inst = Instruments(cfg)
        inst.connect()
        inst.by_name["e709"].set_velocity(1e-3)      # to the wave's first point (95 um) in 0.1 s
        assert [n for n, _ in inst.stoppable()] == ["drive", "e709"]       # derived drive first
        rec = RunRecorder(tmp_path / "r.h5", "trip-test", {}, {"force": "N"})
        ctx = RunContext(inst, rec, {}, {})
        status, reason = run_protocol(_TripAfterWave({}), ctx)
        rec.close(status, reason)
        assert status == "failed" and "interlock" in reason
        # ask the controller itself, on a second connection
        probe = PIGCS2(open_transport(url, name="probe", timeout=1.0), name="probe", model="E-709")
        assert probe.wave_running() is False
        p1 = probe.position()
        time.sleep(0.1)
        assert probe.position() == pytest.approx(p1, abs=1e-9)
        probe.close()
        inst.close()
        from capillab.analysis.runfile import read_run

        kinds = [e.kind for e in read_run(tmp_path / "r.h5").events]
        assert "interlock" in kinds and kinds.count("stop") >= 2
    finally:
        sim.stop()


class _Unstoppable:
    name = "stuck"

    def stop(self):
        raise OSError("link stalled")


def test_a_stop_that_is_not_confirmed_fails_a_completed_run(tmp_path):
    from fakes import FakeInstruments

    class Quiet(Protocol):
        NAME = "quiet"

        def run(self, ctx):
            pass

    rec = RunRecorder(tmp_path / "q.h5", "quiet", {}, {})
    ctx = RunContext(FakeInstruments(gen=_Unstoppable()), rec, {}, {})
    status, reason = run_protocol(Quiet({}), ctx)
    rec.close(status, reason)
    assert status == "failed"
    assert "stop not confirmed" in reason and "gen" in reason and "may still be moving" in reason


def test_trip_raises_with_the_unconfirmed_instrument_named(tmp_path):
    from fakes import FakeInstruments

    rec = RunRecorder(tmp_path / "t.h5", "x", {}, {"force": "N"})
    ctx = RunContext(FakeInstruments(gen=_Unstoppable()), rec, {}, {})
    ctx.interlocks.add("force", None, 1.0, "test")
    with pytest.raises(RunFailed, match="stop NOT confirmed by gen"):
        ctx.record("force", 0.0, 2.0)
    rec.close("failed", "test")
