"""The environmental box of the nanonewton bench (Lambert 2010, sec. 5.4: humidity between 50 %
and 85 %) and its two instruments, written from their public references (never from the
drivers):

- ``EnvironmentBox``: a well-mixed box fed by a dry and a wet air line. With flows Q_d, Q_w
  (m^3/s) into a volume V the humidity relaxes to the mixture's, RH_in = (Q_w RH_wet + Q_d
  RH_dry) / (Q_w + Q_d), with the time constant V / (Q_w + Q_d); a slow leak pulls it towards
  the room's humidity. Without flows an operator sets the humidity by hand (``set_humidity``,
  e.g. a humidifier), reached with its own time constant. Exact exponentials between changes.
  A shut-off valve on the gas supply (``set_supply``; a normally-closed solenoid on a relay,
  simulators/relay_sim.py) stops every controller's flow while it is closed, whatever the
  setpoints.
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
  manual p. 10, "Data Format"); setpoints, holds (``HP``/``HC``/``C``), gas select (``G<n>``,
  ``??G*``), register reads and writes (``R122``, ``W46=8``), lock, tares and ``VE`` (MC-Series
  manual p. 43 quick command guide; Standard Devices manual Rev. 0, p. 32); anything else
  ``?``. The flow follows the setpoint with a first-order lag (assumed 50 ms). Factory serial
  settings: 19200 baud 8N1 (``ALICAT_BAUD``).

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
        # the gas supply upstream of every controller: open unless a shut-off valve is fitted
        # (``set_supply``), and then closed until its relay is energised
        self.supply_open = True
        self.controllers: list = []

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

    def set_supply(self, open_: bool) -> None:
        """The supply valve upstream of the controllers opens or closes: with it closed no gas
        reaches any controller, whatever its setpoint (each one's flow decays to 0 with its
        own lag), and the box only leaks towards the room."""
        with self.lock:
            self.advance()
            for c in self.controllers:
                c.before_supply_change()
            self.supply_open = bool(open_)
            for c in self.controllers:
                c.after_supply_change()
            self.changes.append((self._t, "supply", float(self.supply_open)))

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


def _answer_cr_lines(sim, data: bytes) -> bytes:
    """The replies to every whole command line (CR-terminated, a LF ignored) in ``sim``'s
    buffer after ``data``; the rest stays buffered. Both instruments take CR-terminated
    commands (HMT330 user's guide, serial commands; Alicat serial primer)."""
    sim._buf += data
    out = b""
    while b"\r" in sim._buf:
        line, sim._buf = sim._buf.split(b"\r", 1)
        out += sim._command(line.replace(b"\n", b"").decode("ascii", "replace"))
    return out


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
            return _answer_cr_lines(self, data)

    def tick(self) -> bytes:
        """Continuous output (``R``) due now, if any."""
        with self.lock:
            if not self.running or _clock.now() < self._next:
                return b""
            self._next += self.interval
            return self._output()


# --- Alicat MC --------------------------------------------------------------------------------

SLPM = 1e-3 / 60.0


#: Alicat's standard gas table (Mass Flow Gas Select, MC-Series manual gas list; numbers as
#: ``G<number>`` takes them): number -> (short name, long name)
ALICAT_GASES = {
    0: ("Air", "Air"), 1: ("Ar", "Argon"), 2: ("CH4", "Methane"), 3: ("CO", "Carbon Monoxide"),
    4: ("CO2", "Carbon Dioxide"), 5: ("C2H6", "Ethane"), 6: ("H2", "Hydrogen"), 7: ("He", "Helium"),
    8: ("N2", "Nitrogen"), 9: ("N2O", "Nitrous Oxide"), 10: ("Ne", "Neon"), 11: ("O2", "Oxygen"),
    12: ("C3H8", "Propane"), 13: ("nC4H10", "normal-Butane"), 14: ("C2H2", "Acetylene"),
    15: ("C2H4", "Ethylene"), 16: ("iC4H10", "iso-Butane"), 17: ("Kr", "Krypton"), 18: ("Xe", "Xenon"),
    19: ("SF6", "Sulfur Hexafluoride"), 20: ("C-25", "75% Argon / 25% CO2"),
    21: ("C-10", "90% Argon / 10% CO2"), 22: ("C-8", "92% Argon / 8% CO2"),
    23: ("C-2", "98% Argon / 2% CO2"), 24: ("C-75", "75% CO2 / 25% Argon"),
    25: ("A-75", "75% Argon / 25% Helium"), 26: ("A-25", "75% Helium / 25% Argon"),
    27: ("A1025", "90% Helium / 7.5% Argon / 2.5% CO2"), 28: ("Star29", "Stargon CS"),
    29: ("P-5", "95% Argon / 5% Methane"),
}
#: factory default serial settings: 19200 baud, 8N1, unit ID A (Alicat IM/MC manuals,
#: "Establishing Communication": default connection settings)
ALICAT_BAUD = 19200
#: registers served by ``R<n>`` / ``W<n>=<v>`` (Serial Primer; numbers as numat's client uses them):
#: 21/22/23 loop P/D/I gains, 46 gas (low 9 bits), 85 loop type (2: PD2I), 91 streaming interval
#: (ms), 122 loop control variable (37 mass flow, 36 volumetric flow, 34 absolute pressure)
ALICAT_REGISTERS = {21: 100, 22: 5000, 23: 0, 46: 0, 85: 2, 91: 50, 122: 37}
_LOOP_VARIABLES = (34, 36, 37, 38, 39)


class AlicatSim:
    """Alicat MC mass-flow controller (MC-Series manual pp. 36-43 and its quick serial command
    guide, Standard Devices manual Rev. 0 p. 32, Serial Primer). Commands are case-insensitive,
    ``<unit id><command><CR>``; the legacy ``$$`` prefix some clients put before a command
    (numat's ``$$W46``, ``$$L``) is accepted and ignored. Served:

    - poll (``A``): the data frame ``id pressure temperature vol-flow mass-flow setpoint gas
      [HLD] [MOV] [LCK]``;
    - setpoint: ``S<float>`` and the integer form ``<n>`` (64000 = full scale); ``LS`` reads it
      (``id current requested 7 SLPM``, format assumed), ``LS <float>`` sets it;
    - hold: ``HP`` holds the valve at its present position (the flow stays where it is), ``HC``
      holds it closed, ``C`` cancels, ``H`` is the old form of ``HP``; each answers the frame;
    - gas: ``G<number>`` selects a gas of ALICAT_GASES and answers the frame with its short
      name (format assumed); ``??G*`` lists the table, one ``id G<nn> <short> <long>`` line each;
    - registers: ``R<n>`` -> ``id nnn = value`` (the format numat's client parses), ``W<n>=<v>``
      writes and answers the same; register 46's low 9 bits are the gas, 122 the control
      variable (37: mass flow);
    - ``V`` (tare flow) and ``PC`` (tare pressure) answer the frame; ``L``/``U`` lock and unlock
      the front panel (``LCK`` in the frame); ``VE`` the firmware; ``??M*`` manufacturer lines;
      ``@=<id>`` changes the unit ID (answers the frame under the new ID).

    Refused with ``?``: streaming (``@=@``), totalizer (``T``, ``TB``), COMPOSER mixes (``GM``,
    ``GD``), ramping (``SR``, ``LSRC``), ``??D*``, any other command.
    """

    def __init__(self, box: EnvironmentBox, line: str, unit_id: str = "A", full_scale_slpm: float = 1.0,
                 gas: str = "Air", lag: float = 0.05, seed: int = 11):
        self.box, self.line, self.id = box, line, unit_id.upper()
        self.full_scale = full_scale_slpm
        self.lag = lag
        self.setpoint = 0.0
        self.hold_mode: str | None = None      # None, "closed" or "position"
        self._held_flow = 0.0
        self.locked = False
        self.registers = dict(ALICAT_REGISTERS)
        names = {short: n for n, (short, _) in ALICAT_GASES.items()}
        self.registers[46] = names.get(gas, 0)
        self._flow0, self._t_set = 0.0, _clock.now()
        self._buf = b""
        self.rng = np.random.default_rng(seed)
        self.commands: list[str] = []
        box.controllers.append(self)

    @property
    def hold(self) -> bool:
        return self.hold_mode is not None

    @property
    def gas(self) -> str:
        return ALICAT_GASES.get(self.registers[46] & 0x1FF, ("Air", "Air"))[0]

    def _target(self) -> float:
        if self.hold_mode == "closed" or not self.box.supply_open:
            return 0.0
        if self.hold_mode == "position":
            return self._held_flow
        return self.setpoint

    def _flow(self) -> float:
        target = self._target()
        w = math.exp(-(_clock.now() - self._t_set) / self.lag)
        return target + (self._flow0 - target) * w

    def _retarget(self) -> None:
        self._flow0, self._t_set = self._flow(), _clock.now()

    def _apply_flow(self) -> None:
        self.box.set_flow(self.line, self._target() * SLPM)

    def before_supply_change(self) -> None:
        """The flow as it is now is where the lag starts from (the box calls it, locked)."""
        self._retarget()

    def after_supply_change(self) -> None:
        self._apply_flow()

    def frame(self) -> bytes:
        mass = max(self._flow() + self.rng.normal(0.0, 2e-4 * self.full_scale), 0.0)
        t_c = self.box.temperature() - 273.15
        p = 14.70 + self.rng.normal(0.0, 0.005)
        vol = mass * (t_c + 273.15) / 298.15 * 14.696 / p
        status = " HLD" if self.hold else ""
        over = " MOV" if mass > 1.1 * self.full_scale else ""
        lock = " LCK" if self.locked else ""
        return (f"{self.id} {p:+07.2f} {t_c:+07.2f} {vol:+08.4f} {mass:+08.4f} {self.setpoint:+08.4f} "
                f"{self.gas}{status}{over}{lock}\r").encode()

    def _set_setpoint(self, value: float) -> bytes:
        if not math.isfinite(value):
            return b"?\r"
        self._retarget()
        self.setpoint = min(max(value, 0.0), self.full_scale)
        self._apply_flow()
        return self.frame()

    def _hold(self, mode: str | None) -> bytes:
        held = self._flow()
        self._retarget()
        self.hold_mode = mode
        self._held_flow = held
        self._apply_flow()
        return self.frame()

    def _register(self, cmd: str) -> bytes:
        m = re.fullmatch(r"([RW])\s*(\d+)(?:\s*=\s*([+-]?\d+))?", cmd)
        if not m or (m.group(1) == "W") != (m.group(3) is not None):
            return b"?\r"
        reg = int(m.group(2))
        if reg not in self.registers:
            return b"?\r"
        if m.group(1) == "W":
            value = int(m.group(3))
            if reg == 46 and (value & 0x1FF) not in ALICAT_GASES:
                return b"?\r"
            if reg == 122 and value not in _LOOP_VARIABLES:
                return b"?\r"
            self.registers[reg] = value
        return f"{self.id} {reg:03d} = {self.registers[reg]}\r".encode()

    def _command(self, text: str) -> bytes:
        if not text or text[0].upper() != self.id:
            return b""                       # another unit's line: stay silent
        self.commands.append(text)
        cmd = text[1:].strip().upper()
        if cmd.startswith("$$"):
            cmd = cmd[2:].strip()
        if cmd == "":
            return self.frame()
        if re.fullmatch(r"S\s*[+-]?(\d+(\.\d*)?|\.\d+)([E][+-]?\d+)?", cmd):
            return self._set_setpoint(float(cmd[1:].strip()))
        if re.fullmatch(r"\d+", cmd):                         # integer setpoint, 64000 = full scale
            return self._set_setpoint(int(cmd) / 64000 * self.full_scale)
        if cmd == "LS":
            return f"{self.id} {self.setpoint:+.4f} {self.setpoint:+.4f} 7 SLPM\r".encode()
        if cmd.startswith("LS ") and re.fullmatch(r"[+-]?(\d+(\.\d*)?|\.\d+)", cmd[3:].strip()):
            self._set_setpoint(float(cmd[3:].strip()))
            return f"{self.id} {self.setpoint:+.4f} {self.setpoint:+.4f} 7 SLPM\r".encode()
        if cmd in ("HP", "H"):
            return self._hold("position")
        if cmd == "HC":
            return self._hold("closed")
        if cmd == "C":
            return self._hold(None)
        if re.fullmatch(r"G\s*\d+", cmd):
            n = int(cmd[1:].strip())
            if n not in ALICAT_GASES:
                return b"?\r"
            self.registers[46] = (self.registers[46] & ~0x1FF) | n
            return self.frame()
        if cmd == "??G*":
            return b"".join(f"{self.id} G{n:02d} {short:<7} {long}\r".encode()
                            for n, (short, long) in ALICAT_GASES.items())
        if cmd == "??M*":
            lines = ["Alicat Scientific Inc.", "www.alicat.com", "MC-1SLPM-D (simulated)",
                     "SIMULATED", "10v20.0-R24"]
            return b"".join(f"{self.id} M{i:02d} {x}\r".encode() for i, x in enumerate(lines))
        if cmd[:1] in ("R", "W") and re.fullmatch(r"[RW]\s*\d+.*", cmd):
            return self._register(cmd)
        if cmd in ("V", "PC"):
            return self.frame()
        if cmd in ("L", "U"):
            self.locked = cmd == "L"
            return self.frame()
        if cmd == "VE":
            return f"{self.id} 10v20.0-R24\r".encode()
        if re.fullmatch(r"@\s*=\s*[A-Z]", cmd):
            self.id = cmd[-1]
            return self.frame()
        return b"?\r"

    def feed(self, data: bytes) -> bytes:
        # under the box's lock: the supply valve (another server's thread) changes the flow too
        with self.box.lock:
            return _answer_cr_lines(self, data)


class PushPtyServer(PtyServer):
    """A pty for an instrument that also sends unprompted output: PtyServer's own ``tick()``
    hook (simulators/server.py), looked at every 20 ms (the HMT330's INTV floor is 50 ms)."""

    poll = 0.02
