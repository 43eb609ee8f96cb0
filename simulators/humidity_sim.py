"""The environmental box of the nanonewton bench (Lambert 2010, sec. 5.4: humidity between 50 %
and 85 %) and its two instruments, written from their public references (never from the
drivers):

- ``EnvironmentBox``: a well-mixed box fed by a dry and a wet air line. With flows Q_d, Q_w
  (m^3/s) into a volume V the humidity relaxes to the mixture's, RH_in = (Q_w RH_wet + Q_d
  RH_dry) / (Q_w + Q_d), with the time constant V / (Q_w + Q_d); a slow leak pulls it towards
  the room's humidity. Without flows an operator sets the humidity by hand (``set_humidity``,
  e.g. a humidifier), reached with its own time constant. Exact exponentials between changes.
- ``HMT330Sim``: a Vaisala HMT330 user port. Commands end with CR, case-insensitive; ``SEND``
  outputs one reading, ``R`` starts continuous output at the ``INTV`` interval, ``S`` stops it
  (HMT310 User's Guide M210619EN-E, p. 40, Table 6); ``FORM`` takes a format of quantities
  (``RH``, ``T``), length modifiers ``x.y``, unit fields ``Un``, string constants and ``#t #r
  #n`` and answers ``OK``; ``FORM /`` restores the default (HMT330 User's Guide M210566EN-K,
  p. 102, Table 27 and its examples). Echo is off (HMT130 User's Guide p. 51, ECHO default OFF).
  An unknown command is answered ``Unknown command`` (assumed).
- ``AlicatSim``: an Alicat MC mass-flow controller. A line is ``<unit id><command><CR>``; only
  the unit with that ID answers (MC-Series manual p. 36, "Polling Mode"); the poll answers the
  data frame ``id pressure temperature vol-flow mass-flow setpoint gas [status]`` (Alicat IM
  manual p. 10, "Data Format"); ``S<value>`` takes a floating-point setpoint and answers the
  frame; ``HC`` holds the valve closed (status ``HLD``), ``C`` cancels (MC-Series manual p. 43;
  Standard Devices manual Rev. 0, p. 32); ``VE`` the firmware; anything else ``?``. The flow
  follows the setpoint with a first-order lag (assumed 50 ms).

The HMT330's unprompted output (``R`` mode) goes out through the servers' ``tick()`` hook
(simulators/server.py); ``PushPtyServer`` is a PtyServer that looks for it more often.
"""
from __future__ import annotations

import math
import re
import threading
from dataclasses import dataclass

import numpy as np

from capillab import clock as _clock

from .server import PtyServer


@dataclass
class BoxConfig:
    volume: float = 5e-6              # m^3 (a 5 mL box round the tip and the substrate)
    rh_dry: float = 0.02              # dry line (bottled air)
    rh_wet: float = 0.97              # wet line (bubbler, not quite saturated)
    rh_start: float = 0.45
    rh_room: float = 0.45
    leak_time: float = 60.0           # s: the box's leak to the room
    manual_time: float = 0.25         # s: the operator's humidifier/valve, by hand
    temperature: float = 293.15       # K
    temperature_drift: float = 0.01   # K amplitude (the seed saw 0.03 K over 30 min)
    temperature_period: float = 60.0  # s
    rh_noise: float = 0.0005          # transmitter noise (fraction)
    t_noise: float = 0.005            # K


class EnvironmentBox:
    def __init__(self, config: BoxConfig | None = None, clock=_clock.now, seed: int = 7):
        self.cfg = cfg = config or BoxConfig()
        self.clock = clock
        self.lock = threading.RLock()
        self.rng = np.random.default_rng(seed)
        self.t0 = clock()
        self._t = 0.0
        self._rh = cfg.rh_start
        self.flows = {"dry": 0.0, "wet": 0.0}
        self.manual_target: float | None = None
        self.changes: list[tuple[float, str, float]] = []

    def now(self) -> float:
        return self.clock() - self.t0

    def _rates(self):
        cfg = self.cfg
        q = self.flows["dry"] + self.flows["wet"]
        terms = []
        if q > 0:
            terms.append(((self.flows["wet"] * cfg.rh_wet + self.flows["dry"] * cfg.rh_dry) / q, q / cfg.volume))
        if self.manual_target is not None:
            terms.append((self.manual_target, 1.0 / cfg.manual_time))
        terms.append((cfg.rh_room, 1.0 / cfg.leak_time))
        rate = sum(r for _, r in terms)
        return sum(x * r for x, r in terms) / rate, rate

    def advance(self, t: float | None = None) -> None:
        with self.lock:
            t = self.now() if t is None else t
            if t <= self._t:
                return
            target, rate = self._rates()
            self._rh = target + (self._rh - target) * math.exp(-rate * (t - self._t))
            self._t = t

    def humidity(self) -> float:
        """The box's true relative humidity now (fraction)."""
        with self.lock:
            self.advance()
            return self._rh

    def temperature(self, t: float | None = None) -> float:
        cfg = self.cfg
        t = self.now() if t is None else t
        return cfg.temperature + cfg.temperature_drift * math.sin(2 * math.pi * t / cfg.temperature_period)

    def set_flow(self, line: str, flow: float) -> None:
        with self.lock:
            self.advance()
            self.flows[line] = max(0.0, float(flow))
            self.changes.append((self._t, f"{line}-flow", self.flows[line]))

    def set_humidity(self, rh: float) -> None:
        """An operator action: set the humidity by hand (a humidifier or a valve) to ``rh``."""
        if not 0.0 <= rh <= 1.0:
            raise ValueError(f"relative humidity must lie in 0..1, got {rh}")
        with self.lock:
            self.advance()
            self.manual_target = float(rh)
            self.changes.append((self._t, "manual", float(rh)))

    def reading(self) -> tuple[float, float]:
        """What a transmitter reads: (RH fraction, T K) with its noise."""
        cfg = self.cfg
        return (self.humidity() + self.rng.normal(0.0, cfg.rh_noise),
                self.temperature() + self.rng.normal(0.0, cfg.t_noise))


# --- Vaisala HMT330 --------------------------------------------------------------------------

DEFAULT_FORM = '"RH=" 4.1 RH " " U5 "T=" 4.1 T " " U3 #r #n'
_TOKEN = re.compile(r'"[^"]*"|\S+')


class HMT330Sim:
    def __init__(self, box: EnvironmentBox, interval: float = 1.0):
        self.box = box
        self.form = DEFAULT_FORM
        self.metric = True
        self.interval = interval
        self.running = False
        self._next = 0.0
        self._buf = b""
        self.lock = threading.Lock()
        self.probe_failed = False
        self.commands: list[str] = []

    def _output(self) -> bytes:
        rh, t = self.box.reading()
        values = {"RH": (100.0 * rh, "%RH"), "T": (t - 273.15, "'C") if self.metric
                  else ((t - 273.15) * 9 / 5 + 32, "'F")}
        out, length, last_unit = [], None, ""
        for tok in _TOKEN.findall(self.form):
            up = tok.upper()
            if tok.startswith('"'):
                out.append(tok[1:-1])
            elif re.fullmatch(r"\d+\.\d+", tok):
                length = tuple(int(x) for x in tok.split("."))
            elif up in values:
                v, last_unit = values[up]
                x, y = length or (3, 1)
                out.append("*" * (x + y) if self.probe_failed else f"{v:{x + y}.{y}f}")
                length = None
            elif re.fullmatch(r"U\d*", up):
                width = int(up[1:] or 0)
                out.append(last_unit.ljust(width) if width else last_unit)
            elif up == "#T":
                out.append("\t")
            elif up == "#R":
                out.append("\r")
            elif up == "#N":
                out.append("\n")
            elif re.fullmatch(r"#\d{3}", tok):
                out.append(chr(int(tok[1:])))
        return "".join(out).encode("ascii", "replace")

    def _command(self, line: str) -> bytes:
        self.commands.append(line)
        word, _, rest = line.strip().partition(" ")
        word = word.upper()
        rest = rest.strip()
        if word == "S":
            self.running = False
            return b""
        if word == "R":
            self.running = True
            self._next = _clock.now() + self.interval
            return self._output()
        if word == "SEND":
            return self._output()
        if word == "FORM":
            if not rest:
                return (self.form + "\r\n").encode()
            self.form = DEFAULT_FORM if rest == "/" else rest
            return b"OK\r\n"
        if word == "INTV":
            parts = rest.split()
            if parts:
                try:
                    n = int(parts[0])
                except ValueError:
                    return b"Unknown command\r\n"
                unit = (parts[1].upper() if len(parts) > 1 else "S")
                self.interval = max(n * {"S": 1, "MIN": 60, "H": 3600}.get(unit, 1), 0.05)
            return f"Output intrv. : {self.interval:g} S\r\n".encode()
        if word == "UNIT":
            if rest.upper().startswith("N"):
                self.metric = False
            elif rest.upper().startswith("M"):
                self.metric = True
            return f"Units : {'metric' if self.metric else 'non metric'}\r\n".encode()
        if word == "VERS":
            return b"HMT330 / 5.16\r\n"
        if not word:
            return b""
        return b"Unknown command\r\n"

    def feed(self, data: bytes) -> bytes:
        with self.lock:
            self._buf += data
            out = b""
            while b"\r" in self._buf:
                line, self._buf = self._buf.split(b"\r", 1)
                out += self._command(line.replace(b"\n", b"").decode("ascii", "replace"))
            return out

    def tick(self) -> bytes:
        """Continuous output (``R``) due now, if any."""
        with self.lock:
            if not self.running or _clock.now() < self._next:
                return b""
            self._next += self.interval
            return self._output()


# --- Alicat MC --------------------------------------------------------------------------------

SLPM = 1e-3 / 60.0


class AlicatSim:
    def __init__(self, box: EnvironmentBox, line: str, unit_id: str = "A", full_scale_slpm: float = 1.0,
                 gas: str = "Air", lag: float = 0.05, seed: int = 11):
        self.box, self.line, self.id = box, line, unit_id.upper()
        self.full_scale = full_scale_slpm
        self.gas, self.lag = gas, lag
        self.setpoint = 0.0
        self.hold = False
        self._flow0, self._t_set = 0.0, _clock.now()
        self._buf = b""
        self.rng = np.random.default_rng(seed)
        self.commands: list[str] = []

    def _flow(self) -> float:
        target = 0.0 if self.hold else self.setpoint
        w = math.exp(-(_clock.now() - self._t_set) / self.lag)
        return target + (self._flow0 - target) * w

    def _retarget(self) -> None:
        self._flow0, self._t_set = self._flow(), _clock.now()

    def frame(self) -> bytes:
        mass = max(self._flow() + self.rng.normal(0.0, 2e-4 * self.full_scale), 0.0)
        t_c = self.box.temperature() - 273.15
        p = 14.70 + self.rng.normal(0.0, 0.005)
        vol = mass * (t_c + 273.15) / 298.15 * 14.696 / p
        status = " HLD" if self.hold else ""
        over = " MOV" if mass > 1.1 * self.full_scale else ""
        return (f"{self.id} {p:+07.2f} {t_c:+07.2f} {vol:+08.4f} {mass:+08.4f} {self.setpoint:+08.4f} "
                f"{self.gas}{status}{over}\r").encode()

    def _command(self, text: str) -> bytes:
        if not text or text[0].upper() != self.id:
            return b""                       # another unit's line: stay silent
        self.commands.append(text)
        cmd = text[1:].strip().upper()
        if cmd == "":
            return self.frame()
        if cmd.startswith("S") and cmd not in ("S",):
            try:
                value = float(cmd[1:].strip())
            except ValueError:
                return b"?\r"
            if not math.isfinite(value):
                return b"?\r"
            self._retarget()
            self.setpoint = min(max(value, 0.0), self.full_scale)
            self.box.set_flow(self.line, 0.0 if self.hold else self.setpoint * SLPM)
            return self.frame()
        if cmd == "HC":
            self._retarget()
            self.hold = True
            self.box.set_flow(self.line, 0.0)
            return self.frame()
        if cmd == "C":
            self._retarget()
            self.hold = False
            self.box.set_flow(self.line, self.setpoint * SLPM)
            return self.frame()
        if cmd == "VE":
            return f"{self.id} 10v20.0-R24\r".encode()
        return b"?\r"

    def feed(self, data: bytes) -> bytes:
        self._buf += data
        out = b""
        while b"\r" in self._buf:
            line, self._buf = self._buf.split(b"\r", 1)
            out += self._command(line.replace(b"\n", b"").decode("ascii", "replace"))
        return out


class PushPtyServer(PtyServer):
    """A pty for an instrument that also sends unprompted output: PtyServer's own ``tick()``
    hook (simulators/server.py), looked at every 20 ms (the HMT330's INTV floor is 50 ms)."""

    poll = 0.02
