"""The force-sensor bench's world: an FT-S270 probe with dry pads (no liquid), whose tip the
operator loads and releases (a "pluck"): the force on the tip is a step up, a hold and a step
down, each faster than a tenth of the sensor's period (the load is applied by a stiff needle
and let go). The sensor's own second-order dynamics, noise and drift are the simulated input's
(simulators/daq_sim.force_sensor_channel); this world only holds the force schedule, on the
time.monotonic clock shared with the simulated input."""
from __future__ import annotations

import numpy as np

from capillab import clock as _clock


class ForceProbeWorld:
    def __init__(self, clock=_clock.now):
        self.clock = clock
        self._pulses: list[tuple[float, float, float]] = []     # (start, end, force)
        self._static: list[tuple[float, float]] = [(float("-inf"), 0.0)]   # (from, force): hung masses
        self.truth: dict = {"method": "force steps on a dry FT-S270 tip (load, hold, release)"}

    def pluck(self, force: float, hold: float, delay: float = 0.0) -> None:
        """Load the tip with ``force`` (N) ``delay`` s from now, hold it ``hold`` s, release."""
        t = self.clock() + delay
        self._pulses = [p for p in self._pulses if p[1] > t - 1.0] + [(t, t + hold, float(force))]

    def hang_mass(self, mass: float) -> None:
        """A proof mass of ``mass`` (kg; its weight at g = 9.81 m/s^2) hangs on the tip from now
        (0: taken off). The mass is what its class says (the OIML tolerance is the calibration's
        uncertainty, not an error drawn here)."""
        self._static.append((self.clock(), 9.81 * float(mass)))

    def force(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros(len(t))
        for start, f in self._static:
            out[t >= start] = f
        for a, b, f in self._pulses:
            out[(t >= a) & (t < b)] += f
        return out

    def dry(self) -> None:
        """The pads are dry (operator step); nothing to do in this world."""
