"""Drivers against their independently written simulators, over the real transports."""
import time

import numpy as np
import pytest

from capillab.drivers.errors import CommandRejected, LimitError, OutOfRange
from capillab.drivers.keyence_lkg import KeyenceLKG
from capillab.drivers.pi_gcs import PIGCS2
from capillab.drivers.transport import open_transport
from capillab.simulators.bench import SimulatedBench


@pytest.fixture(scope="module")
def bench():
    b = SimulatedBench.start("pull-off")
    yield b
    b.stop()


def test_lkg_driver_reads_the_world_in_metres(bench):
    w = bench.world
    lkg = KeyenceLKG(open_transport(bench.config["instruments"]["beam_sensor"]["url"], "lkg"))
    try:
        w.advance()
        truth = w.deflection
        values = [lkg.read() for _ in range(50)]
        assert np.mean(values) == pytest.approx(truth, abs=5e-9)
        lkg.set_sampling_period(100e-6)
        assert lkg.sampling_period() == 100e-6
        lkg.set_offset(0.5e-3)
        assert lkg.offset() == pytest.approx(0.5e-3)
        assert lkg.read() == pytest.approx(truth + 0.5e-3, abs=5e-8)
        lkg.set_offset(0.0)
        lkg.auto_zero(True)
        assert abs(lkg.read()) < 5e-8
        lkg.auto_zero(False)
    finally:
        lkg.close()


def test_lkg_storage_download_recovers_the_world_history(bench):
    lkg = KeyenceLKG(open_transport(bench.config["instruments"]["beam_sensor"]["url"], "lkg"))
    try:
        lkg.set_sampling_period(1e-3)
        lkg.configure_storage(200)
        lkg.storage_clear()
        lkg.storage_start()
        time.sleep(0.25)
        lkg.storage_stop()
        state, count = lkg.storage_status()
        assert state == 0 and count == 200
        data = np.concatenate(list(lkg.storage_download_chunks(chunk=64)))
        assert data.shape == (200,)
        assert np.all(np.isfinite(data))
        whole = lkg.storage_download()
        assert whole.shape == (200,)
        assert np.std(whole - data) < 3e-8      # same stored samples, independent noise draws
    finally:
        lkg.close()


def test_lkg_out_of_range_surfaces(bench):
    w = bench.world
    lkg = KeyenceLKG(open_transport(bench.config["instruments"]["beam_sensor"]["url"], "lkg"))
    saved = w.deflection
    try:
        with w.lock:
            w.deflection = 1.5e-3
            adv, w.advance = w.advance, lambda: None
        with pytest.raises(OutOfRange):
            lkg.read()
    finally:
        w.advance = adv
        w.deflection = saved
        lkg.close()


def test_pi_driver_reference_move_and_errors(bench):
    stage = PIGCS2(open_transport(bench.config["instruments"]["stage"]["url"], "c863"), "c863", "C-863")
    try:
        assert stage.axes() == ["1"]
        assert "C-863" in stage.idn()
        assert stage.limits() == pytest.approx((0.0, 25e-3))
        if not stage.referenced():
            with pytest.raises(CommandRejected) as exc:
                stage.move_to(6e-3)
            assert exc.value.code == 5
            stage.servo(True)
            stage.reference()
        assert stage.referenced()
        start = stage.position()
        stage.set_velocity(2e-3)
        assert stage.velocity() == pytest.approx(2e-3)
        stage.move_to(start + 0.3e-3)                    # 0.15 s: still moving when asked
        assert not stage.on_target()
        assert stage.moving_mask() == 1 and stage.ready() is False
        stage.wait_on_target(timeout=5)
        assert stage.position() == pytest.approx(start + 0.3e-3, abs=1e-9)
        stage.move_by(-0.3e-3)
        stage.wait_on_target(timeout=5)
        assert stage.position() == pytest.approx(start, abs=1e-9)
        with pytest.raises(LimitError):
            stage.move_to(30e-3)
        stage.move_to(start + 1e-3)
        time.sleep(0.05)
        stage.stop()
        assert stage.on_target() and stage.position() < start + 1e-3
        assert stage.error() == 0
    finally:
        stage.close()


def test_e709_driver_in_micrometres(bench):
    fine = PIGCS2(open_transport(bench.config["instruments"]["fine_stage"]["url"], "e709"), "e709", "E-709")
    try:
        assert fine.axis == "A"
        assert fine.limits() == pytest.approx((0.0, 200e-6))
        fine.set_velocity(1e-3)                          # VEL A 1000 (um/s): 20 um in 20 ms
        assert fine.velocity() == pytest.approx(1e-3)
        fine.move_to(20e-6)
        fine.wait_on_target(timeout=3)
        assert fine.position() == pytest.approx(20e-6, abs=1e-12)
        fine.move_to(0.0)
        fine.wait_on_target(timeout=3)
    finally:
        fine.close()


def test_wave_generator_drive_on_the_simulated_e709():
    from capillab.drivers.piezo import WaveGeneratorDrive

    b = SimulatedBench.start("pi-e709")
    try:
        ctl = PIGCS2(open_transport(b.config["instruments"]["pi-e709"]["url"], "e709"), "e709", "E-709")
        drive = WaveGeneratorDrive(ctl)
        ctl.set_velocity(1e-3)                           # to the wave's first point (95 um) in 0.1 s
        plan = drive.sine(20.0, 10e-6)
        assert plan["frequency"] == pytest.approx(20.0)
        assert ctl.wave_running()
        pos, end = [], time.monotonic() + 0.25          # five periods of the served sine
        while time.monotonic() < end or len(pos) < 60:
            pos.append(ctl.position())
        assert max(pos) - min(pos) == pytest.approx(10e-6, rel=0.05)
        assert np.mean(pos) == pytest.approx(drive.default_centre, abs=1e-6)
        drive.stop()
        assert not ctl.wave_running()
        with pytest.raises(LimitError):
            drive.sine(20.0, 250e-6)
    finally:
        b.stop()
