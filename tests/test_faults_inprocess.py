"""Faults of the in-process instruments: the simulated buffered AI (daq_sim.py) and the
simulated camera (camera_sim.py), through ``set_faults`` as the bench's ``[faults]`` arms them.
They run on a simulated clock, as inside ``run --sim``: the durations asserted are simulated
seconds, exact whatever the machine's load."""
import numpy as np
import pytest

from capillab import clock
from capillab.clock import SimulatedClock
from capillab.simulators.camera_sim import SimulatedCamera
from capillab.simulators.daq_sim import SimulatedVoltageInput


@pytest.fixture(autouse=True)
def simulated_time():
    with clock.using(SimulatedClock()):
        yield


@pytest.fixture
def ai():
    card = SimulatedVoltageInput({"a": lambda t: np.sin(t), "b": lambda t: np.cos(t)}, name="daq")

    def arm(*specs):
        card.set_faults(list(specs))
        card.start(2000.0, 20)                # 10 ms blocks
        return card
    yield arm
    card.stop()


def test_ai_without_faults_is_finite(ai):
    card = ai()
    for _ in range(3):
        assert np.isfinite(card.read_block(0.5).data).all()


def test_ai_nan_once_is_one_sample_then_repeat_is_every_sample(ai):
    card = ai("nan@after=1")
    assert np.isfinite(card.read_block(0.5).data).all()
    b = card.read_block(0.5)
    assert np.isnan(b.data).sum() == 2 and np.isnan(b.data[:, 0]).all()
    assert np.isfinite(card.read_block(0.5).data).all()
    assert card.faults.fired[0].request == "read_block"


def test_ai_nan_repeat(ai):
    card = ai("nan@repeat")
    assert np.isnan(card.read_block(0.5).data).all() and np.isnan(card.read_block(0.5).data).all()


def test_ai_out_of_range_and_garble(ai):
    card = ai("out-of-range", "garble@after=1")
    assert card.read_block(0.5).data[0, 0] >= 1e37
    b = card.read_block(0.5)
    assert np.isfinite(b.data).all() and (abs(b.data[:, 0]) > 1.0).any()


def test_ai_drop_skips_a_block(ai):
    card = ai("drop@after=1")
    a = card.read_block(0.5)
    b = card.read_block(0.5)
    assert b.t0 - a.t0 == pytest.approx(2 * a.n / a.rate)


def test_ai_stall_times_out_on_every_read(ai):
    card = ai("stall@after=1")
    card.read_block(0.5)
    for _ in range(2):
        t0 = clock.now()
        with pytest.raises(TimeoutError):
            card.read_block(0.1)
        assert 0.09 <= clock.now() - t0 < 0.3


def test_ai_delay_past_the_timeout_then_the_block_arrives(ai):
    card = ai("delay@by=300ms")
    with pytest.raises(TimeoutError):
        card.read_block(0.1)
    b = card.read_block(0.1)
    assert b.t0 == pytest.approx(card._t_start)


def test_ai_slow_and_close(ai):
    card = ai("slow@by=80ms", "close@after=2")
    t0 = clock.now()
    card.read_block(0.5)
    assert clock.now() - t0 >= 0.08 - 1e-9
    card.read_block(0.5)
    for _ in range(2):
        with pytest.raises(ConnectionError, match="daq"):
            card.read_block(0.5)
    assert [e.kind for e in card.faults.fired] == ["slow", "close"]


@pytest.fixture(scope="module")
def camera():
    from capillab.simulators import render as synth

    return SimulatedCamera(synth.Scene(width=128, height=96, gap=40, pad_half_width=30))


def test_camera_faults(camera):
    camera.set_faults(["nan", "out-of-range@after=1", "garble@after=2", "drop@after=3", "slow@after=4,by=60ms"])
    f = camera.grab()
    assert np.isnan(f.image).sum() == 256
    assert (camera.grab().image >= 1e37).sum() == 256
    g = camera.grab().image
    assert np.isfinite(g).all() and np.abs(g[:16]).max() > 10
    i = camera.grab().index
    t0 = clock.now()
    j = camera.grab().index
    assert clock.now() - t0 == pytest.approx(0.06) and j == i + 1      # exactly the slow fault's delay
    assert i == f.index + 4                         # the dropped frame is missing
    assert [e.kind for e in camera.faults.fired] == ["nan", "out-of-range", "garble", "drop", "slow"]


def test_camera_stall_and_close(camera):
    camera.set_faults(["stall@after=1,by=100ms"])
    camera.grab()
    with pytest.raises(TimeoutError):
        camera.grab()
    camera.set_faults(["close"])
    with pytest.raises(ConnectionError):
        camera.grab()
    camera.faults = None
    assert np.isfinite(camera.grab().image).all()
