"""FT-S270 and LC-2440 on VoltageInputs; the simulated AI and its datasheet noise."""
import logging

import numpy as np
import pytest

from capillab.drivers.analog_sensors import FemtoToolsFTS270, KeyenceLC2440, Overload
from capillab.simulators.daq_sim import SimulatedVoltageInput, force_sensor_channel


class FixedAI:
    channels = ("a", "b")

    def __init__(self, values):
        self.values = list(values)

    def read(self):
        return np.array([0.0, self.values.pop(0)])

    def identity(self):
        return {"instrument": "fixed"}


def test_ft_s270_conversion_and_guard(caplog):
    ai = FixedAI([2.5 + 2.5e3 * 1e-3, 2.5 + 2.5e3 * 1.7e-3, 2.5 + 2.5e3 * 1.95e-3])
    ft = FemtoToolsFTS270(ai, channel=1, sensitivity=2.5e3, zero=2.5)
    assert ft.read_force() == pytest.approx(1e-3)
    with caplog.at_level(logging.WARNING, logger="capillab"):
        assert ft.read_force() == pytest.approx(1.7e-3)
    assert "beyond 80 % of the range" in caplog.text
    with pytest.raises(Overload, match="trip level"):
        ft.read_force()
    assert ft.identity()["range"] == 2e-3 and ft.identity()["resonance"] == 6400.0


def test_ft_s270_guard_on_a_block():
    ft = FemtoToolsFTS270(FixedAI([]), sensitivity=2.5e3)
    ft.guard(np.array([0.0, 1e-3, -1.5e-3]))
    with pytest.raises(Overload):
        ft.guard(np.array([0.0, -1.92e-3]))


def test_lc2440_scale_and_offset():
    lc = KeyenceLC2440(FixedAI([2.0]), channel=1, scale=0.3e-3, offset=-1e-4)
    assert lc.read() == pytest.approx(0.3e-3 * 2.0 - 1e-4)


@pytest.mark.parametrize("rate, bandwidth, sigma", [(60.0, 30.0, 0.4e-6), (2000.0, 1000.0, 2e-6)])
def test_simulated_ft_s270_noise_matches_the_datasheet(rate, bandwidth, sigma):
    rng = np.random.default_rng(1)
    holder = {}
    ai = SimulatedVoltageInput({"f": force_sensor_channel(lambda t: np.zeros(len(t)), 2.5e3, 2.5,
                                                           lambda: holder["ai"].rate, rng)})
    holder["ai"] = ai
    ai._t_start = 0.0
    ai.rate, ai._block, ai._count = rate, 4000, 0        # generate without waiting in real time
    block = ai.read_block()
    ft = FemtoToolsFTS270(ai, sensitivity=2.5e3, zero=2.5)
    forces = ft.to_force(block.data[0])
    assert np.std(forces) == pytest.approx(sigma, rel=0.2)


def test_simulated_ai_blocks_arrive_in_real_time():
    ai = SimulatedVoltageInput({"x": lambda t: np.zeros(len(t))})
    ai.start(1000.0, 100)
    t0 = __import__("time").monotonic()
    b1 = ai.read_block()
    b2 = ai.read_block()
    assert __import__("time").monotonic() - t0 == pytest.approx(0.2, abs=0.05)
    assert b2.t0 - b1.t0 == pytest.approx(0.1)
    assert b1.n == 100
