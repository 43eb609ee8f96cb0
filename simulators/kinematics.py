"""A stage axis with finite speed and acceleration: trapezoidal moves in world time."""
from __future__ import annotations

import math


class Axis:
    def __init__(self, position: float, velocity: float, acceleration: float,
                 low: float, high: float, referenced: bool = True):
        self.low, self.high = low, high
        self.velocity = velocity
        self.acceleration = acceleration
        self.referenced = referenced
        self.servo = True
        self._start_pos = position
        self._target = position
        self._t0 = 0.0
        self._duration = 0.0
        self._v = velocity
        self.wave = None            # a wave generator's position function, while it runs

    def _plan(self, t: float, target: float) -> None:
        self._start_pos = self.position(t)
        self._target = target
        self._t0 = t
        self._v = self.velocity
        d = abs(target - self._start_pos)
        a, v = self.acceleration, self._v
        if d == 0:
            self._duration = 0.0
        elif d < v * v / a:   # triangular profile
            self._duration = 2.0 * math.sqrt(d / a)
        else:
            self._duration = d / v + v / a

    def move(self, t: float, target: float) -> None:
        self._plan(t, target)

    def target(self) -> float:
        return self._target

    def position(self, t: float) -> float:
        if self.wave is not None:
            p = self.wave(t)
            if p is not None:
                return p
        tau = t - self._t0
        if tau >= self._duration or self._duration == 0:
            return self._target
        d = self._target - self._start_pos
        s = math.copysign(1.0, d)
        dist = abs(d)
        a, v = self.acceleration, self._v
        if dist < v * v / a:
            half = self._duration / 2
            if tau < half:
                x = 0.5 * a * tau * tau
            else:
                r = self._duration - tau
                x = dist - 0.5 * a * r * r
        else:
            ta = v / a
            if tau < ta:
                x = 0.5 * a * tau * tau
            elif tau < self._duration - ta:
                x = 0.5 * a * ta * ta + v * (tau - ta)
            else:
                r = self._duration - tau
                x = dist - 0.5 * a * r * r
        return self._start_pos + s * x

    def moving(self, t: float) -> bool:
        return t - self._t0 < self._duration

    def halt(self, t: float) -> None:
        """Stop where the axis is now (the deceleration distance is neglected)."""
        p = self.position(t)
        self._start_pos = self._target = p
        self._duration = 0.0
