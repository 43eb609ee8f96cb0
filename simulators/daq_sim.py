"""A simulated buffered analog-input card (the in-process stand-in for an NI-DAQmx device).

Blocks arrive in real time at the set rate: ``read_block`` waits until the block's last
sample has been "converted", then returns it with the first sample's time on the
time.monotonic clock. Each channel is a function of time (vectorised): a signal generator or
a world quantity seen through a sensor's transfer (gain, offset, noise, bandwidth).

Faults (simulators/faults.py; ``set_faults``) act per ``read_block``: ``nan`` / ``out-of-range``
/ ``garble`` spoil one sample of the block (``once``) or the whole block (``repeat``) with NaN,
9.9e37 V or uniform garbage in +-1e4 V; ``drop`` loses a block (the next one is returned, the
read waits for it, its t0 shows the gap); ``slow`` returns it late (50-200 ms); ``delay``
(2 s) past the read's timeout raises TimeoutError after waiting the timeout, the block arrives
at the next read; ``stall`` waits the timeout (or ``by``) and raises TimeoutError on every read;
``close`` raises ConnectionError on every read.
"""
from __future__ import annotations

import math

import numpy as np

from capillab import clock as _clock

from .faults import FaultableInstrument


class SimulatedVoltageInput(FaultableInstrument):
    def __init__(self, channels: dict, name: str = "sim-ai", seed: int = 3):
        """``channels``: name -> f(times array) -> volts array."""
        self.name = name
        self.channels = tuple(channels)
        self._funcs = list(channels.values())
        self.rate = None
        self._block = 0
        self._t_start = 0.0
        self._count = 0
        self.rng = np.random.default_rng(seed)
        self.faults = None

    def read(self) -> np.ndarray:
        t = np.array([_clock.now()])
        return np.array([f(t)[0] for f in self._funcs])

    def start(self, rate: float, block_size: int) -> None:
        if not (0 < rate <= 1e6):
            raise ValueError(f"{self.name}: rate must lie in (0, 1 MS/s], got {rate}")
        self.rate, self._block, self._count = float(rate), int(block_size), 0
        self._t_start = _clock.now()

    def read_block(self, timeout: float = 5.0) -> object:
        if self.rate is None:
            raise RuntimeError(f"{self.name}: read_block before start")
        hits = self.faults.check("read_block") if self.faults is not None else []
        kinds = {s.kind: s for s in hits}
        if "close" in kinds:
            raise ConnectionError(f"{self.name}: device lost (simulated fault {kinds['close'].text})")
        if "stall" in kinds:
            by = kinds["stall"].by
            _clock.sleep(min(timeout, by) if by is not None else timeout)
            raise TimeoutError(f"{self.name}: no block within {timeout} s (simulated fault {kinds['stall'].text})")
        extra = sum(self.faults.slow_delay(kinds[k]) for k in ("slow", "delay") if k in kinds)
        if "drop" in kinds:
            self._count += self._block
        t0 = self._t_start + self._count / self.rate
        ready = t0 + self._block / self.rate
        wait = ready - _clock.now() + extra
        if wait > timeout:
            if extra:
                _clock.sleep(max(0.0, timeout))
            raise TimeoutError(f"{self.name}: next block not ready within {timeout} s")
        if wait > 0:
            _clock.sleep(wait)
        t = t0 + np.arange(self._block) / self.rate
        data = np.vstack([f(t) for f in self._funcs])
        for kind, spec in kinds.items():
            if kind in ("nan", "out-of-range", "garble"):
                cols = slice(None) if spec.repeat else slice(0, 1)
                if kind == "nan":
                    data[:, cols] = np.nan
                elif kind == "out-of-range":
                    data[:, cols] = 9.9e37
                else:
                    data[:, cols] = self.rng.uniform(-1e4, 1e4, data[:, cols].shape)
        self._count += self._block
        return _Block(t0, self.rate, data, self.channels)

    def stop(self) -> None:
        self.rate = None

    def identity(self) -> dict:
        return {"instrument": self.name, "kind": "simulated buffered AI", "channels": list(self.channels)}

    def close(self) -> None:
        self.stop()


class _Block:
    """Same fields as drivers.voltage_input.Block (the simulator may not import drivers)."""

    def __init__(self, t0, rate, data, channels):
        self.t0, self.rate, self.data, self.channels = t0, rate, data, channels

    @property
    def n(self) -> int:
        return self.data.shape[1]

    def times(self) -> np.ndarray:
        return self.t0 + np.arange(self.n) / self.rate


def sine_channel(frequency: float, amplitude: float, noise: float, rng) -> callable:
    return lambda t: amplitude * np.sin(2 * math.pi * frequency * t) + rng.normal(0.0, noise, len(t))


class Drift:
    """A sensor's slow zero drift: a linear thermal drift ``rate`` (units/s) plus a random walk
    of ``walk`` (units/sqrt(s)), evaluated on increasing time arrays (state runs on between
    calls; a time before the last one restarts the walk from its value). ``rate`` and ``walk``
    are drawn per bench from its seed (simulators/bench.py) and recorded in its truth."""

    def __init__(self, rate: float, walk: float, rng, t0: float | None = None):
        self.rate, self.walk, self.rng = float(rate), float(walk), rng
        self.t0 = t0
        self._t, self._w = None, 0.0

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if len(t) == 0:
            return np.zeros(0)
        if self.t0 is None:
            self.t0 = float(t[0])
        if self.walk > 0:
            prev = self._t if self._t is not None and self._t <= t[0] else t[0]
            dt = np.diff(np.concatenate([[prev], t]))
            steps = self.rng.standard_normal(len(t)) * self.walk * np.sqrt(np.maximum(dt, 0.0))
            w = self._w + np.cumsum(steps)
            self._w, self._t = float(w[-1]), float(t[-1])
        else:
            w = 0.0
        return self.rate * (t - self.t0) + w


def force_sensor_channel(world_force, sensitivity: float, zero: float, rate_hint: float, rng,
                         noise_30hz: float = 0.4e-6, noise_1khz: float = 2e-6,
                         resonance: float = 6400.0, damping_ratio: float = 0.05, drift=None):
    """FT-S270 voltage for the world's force: zero + sensitivity * (F through the sensor's
    own dynamics) + noise. The sensing element is a second-order system (its resonance near
    6.4 kHz; the damping ratio is assumed), integrated as a digital filter whose state runs
    on from block to block (first-order-hold discretisation; reset when the acquisition
    restarts at another rate). The noise grows with the bandwidth as the
    datasheet states it: 0.4 uN rms at 30 Hz, 2 uN at 1 kHz, i.e. sigma(B) = 0.4 uN
    (B / 30 Hz)^0.459 (a power law through both points), B = rate / 2 (white noise; at most
    the resonance). ``drift``: a Drift (N) added to the force, the zero's thermal drift."""
    from scipy.signal import cont2discrete, lfilter, lfilter_zi

    exponent = math.log(noise_1khz / noise_30hz) / math.log(1000.0 / 30.0)
    state = {"rate": None, "zi": None, "b": None, "a": None, "t_last": None}

    def design(rate):
        # first-order hold: exact for a force linear between samples, with the analog poles
        # mapped exactly (z = e^{pT}): no frequency warping and no delay, at any rate
        w0 = 2 * math.pi * resonance
        num, den, _ = cont2discrete(([w0 * w0], [1.0, 2 * damping_ratio * w0, w0 * w0]), 1.0 / rate,
                                    method="foh")
        b = np.atleast_1d(np.squeeze(num))
        return b / den[0], np.asarray(den) / den[0]

    def channel(t):
        rate = rate_hint()
        force = world_force(t)
        restart = state["t_last"] is None or len(t) == 0 or abs(t[0] - state["t_last"] - 1.0 / rate) > 0.5 / rate
        if rate != state["rate"] or restart:
            state["b"], state["a"] = design(rate)
            state["rate"] = rate
            state["zi"] = lfilter_zi(state["b"], state["a"]) * (force[0] if len(force) else 0.0)
        seen, state["zi"] = lfilter(state["b"], state["a"], force, zi=state["zi"])
        if len(t):
            state["t_last"] = t[-1]
        bandwidth = min(rate / 2.0, resonance)
        sigma = noise_30hz * (bandwidth / 30.0) ** exponent
        offset = drift(t) if drift is not None else 0.0
        return zero + sensitivity * (seen + offset + rng.normal(0.0, sigma, len(t)))
    return channel
