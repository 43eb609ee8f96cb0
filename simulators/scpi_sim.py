"""Simulated SCPI instruments over TCP (port 5025 style), written from the 33220A user's
guide and the SCPI standard as summarised in docs/design.md section 2, not from the drivers:
case-insensitive headers in short or long form, ';'-separated commands, a real error queue
(SYST:ERR? pops the oldest; ``+0,"No error"`` when empty; 20 entries, then -350).

- Agilent33220ASim: function, frequency, amplitude (Vpp/Vrms), offset, output, load.
- Dmm34461ASim: CONF:VOLT:DC, NPLC, autozero, SAMP:COUN/TRIG:COUN, INIT/FETC?/READ?, MEAS:VOLT:DC?,
  with the integration time modelled from NPLC, line frequency and autozero.
"""
from __future__ import annotations

import math

import numpy as np

NO_ERROR = '+0,"No error"'
ERRORS = {-100: "Command error", -102: "Syntax error", -104: "Data type error",
          -108: "Parameter not allowed", -109: "Missing parameter", -113: "Undefined header",
          -221: "Settings conflict", -222: "Data out of range", -230: "Data corrupt or stale",
          -350: "Queue overflow"}

from capillab import clock as _clock


def _node(word: str, mnemonic: str) -> bool:
    """SCPI keyword match: the short form is the mnemonic's upper-case letters."""
    short = "".join(c for c in mnemonic if c.isupper() or c.isdigit())
    w = word.upper()
    return w == short or w == mnemonic.upper()


def match(header: str, pattern: str) -> bool:
    """``pattern`` like 'VOLTage:OFFSet?' with an optional leading root such as '[SOURce:]'
    or '[SENSe:]' (SCPI-99 vol. 1, 7.6.1: optional nodes may be omitted)."""
    root = None
    pat = pattern
    if pattern.startswith("["):
        root, _, pat = pattern[1:].partition(":]")
    hq, pq = header.endswith("?"), pat.endswith("?")
    if hq != pq:
        return False
    hn = header.rstrip("?").lstrip(":").split(":")
    pn = pat.rstrip("?").split(":")
    if root and len(hn) == len(pn) + 1 and _node(hn[0], root):
        hn = hn[1:]
    return len(hn) == len(pn) and all(_node(h, p) for h, p in zip(hn, pn))


class ScpiSim:
    IDN = "Simulated,SCPI,0,1.0"

    def __init__(self):
        self.queue: list[str] = []
        self._inbuf = b""

    def push_error(self, code: int) -> None:
        if len(self.queue) >= 20:
            self.queue[-1] = f'-350,"{ERRORS[-350]}"'
            return
        self.queue.append(f'{code:+d},"{ERRORS[code]}"')

    def feed(self, data: bytes) -> bytes:
        self._inbuf += data
        out = b""
        while b"\n" in self._inbuf:
            line, self._inbuf = self._inbuf.split(b"\n", 1)
            replies = []
            for unit in line.decode("ascii", "replace").strip().split(";"):
                unit = unit.strip()
                if unit:
                    r = self.handle_unit(unit)
                    if r is not None:
                        replies.append(r)
            if replies:
                out += (";".join(replies) + "\n").encode()
        return out

    def handle_unit(self, unit: str):
        header, _, arg = unit.partition(" ")
        arg = arg.strip()
        if header == "*IDN?":
            return self.IDN
        if header.upper() in ("*RST", "*CLS"):
            if header.upper() == "*CLS":
                self.queue.clear()
            else:
                self.reset()
            return None
        if header.upper() == "*OPC?":
            return "1"
        if match(header, "SYSTem:ERRor?") or match(header, "SYSTem:ERRor:NEXT?"):
            return self.queue.pop(0) if self.queue else NO_ERROR
        reply = self.handle(header, arg)
        if reply is False:
            self.push_error(-113)
            return None
        return reply

    def reset(self) -> None:
        pass

    def handle(self, header: str, arg: str):
        return False

    @staticmethod
    def number(arg: str, minimum: float, maximum: float):
        a = arg.strip().upper()
        if a in ("MIN", "MINIMUM"):
            return minimum
        if a in ("MAX", "MAXIMUM"):
            return maximum
        try:
            return float(a)
        except ValueError:
            return None

    @staticmethod
    def fmt(v: float) -> str:
        return f"{v:+.13E}"


class Agilent33220ASim(ScpiSim):
    """Agilent 33220A (User's Guide, chapter 4 Remote Interface Reference):

    - ``FUNCtion SIN|SQU|RAMP``: a function whose maximum frequency is below the present one
      brings the frequency down to that maximum, with -221 "Settings conflict".
    - ``FREQuency``: 1 uHz .. the function's maximum (sine/square 20 MHz, ramp 200 kHz), else -222.
    - ``VOLTage`` / ``VOLTage:OFFSet`` obey |offset| + Vpp/2 <= Vmax, Vmax = 5 V into 50 ohm,
      10 V into high impedance (p. 184). A new offset that breaks it is set and the amplitude
      reduced, with -221 "Settings conflict" (p. 184); a new amplitude that breaks it is set and
      the offset reduced, with -221 (the same rule from the other side: assumed symmetric).
      Amplitude range 10 mVpp .. 10 Vpp into 50 ohm (x2 into high impedance), else -222.
    - ``APPLy:SINusoid|SQUare|RAMP [f[,amp[,offset]]]`` sets all of them at once, checked
      together (DEF: 1 kHz, 100 mVpp, 0 V); out-of-range values are adjusted with -222 "Data out
      of range" (User's Guide, "Using the APPLy Command"). APPLy leaves the termination alone
      and, here, the output state (the driver switches the output explicitly).
    - ``APPLy?`` -> ``"SIN +1.0000000000000E+03,+1.0000000000000E-01,+0.0000000000000E+00"``.
    - ``OUTPut:LOAD <ohms>|INF`` (1 ohm..10 kohm); limits scale with 2R/(R+50).
    """

    IDN = "Agilent Technologies,33220A,MY44000001,2.02-2.02-22-2"
    MAX_FREQ = {"SIN": 20e6, "SQU": 20e6, "RAMP": 200e3}
    NAMES = {"SIN": "SIN", "SINUSOID": "SIN", "SQU": "SQU", "SQUARE": "SQU", "RAMP": "RAMP"}

    def __init__(self):
        super().__init__()
        self.reset()
        self.changes: list[tuple[float, str, object]] = []

    def reset(self) -> None:
        self.func, self.freq, self.vpp, self.offset = "SIN", 1e3, 0.1, 0.0
        self.unit, self.output, self.load = "VPP", False, 50.0

    def _set(self, key, value):
        setattr(self, key, value)
        self.changes.append((_clock.now(), key, value))

    def voltage(self, t):
        """Output voltage at monotonic times t (into the configured load)."""
        t = np.asarray(t, dtype=float)
        if not self.output:
            return np.zeros_like(t)
        w = 2 * math.pi * self.freq * t
        a = self.vpp / 2
        if self.func == "SIN":
            wave = np.sin(w)
        elif self.func == "SQU":
            wave = np.sign(np.sin(w))
        else:
            wave = 2 * (((self.freq * t) % 1.0)) - 1
        return self.offset + a * wave

    # limits for the present termination
    def _k(self) -> float:
        return 2.0 if self.load > 1e30 else 2.0 * self.load / (self.load + 50.0)

    def vmax(self) -> float:
        return 5.0 * self._k()

    def vpp_range(self) -> tuple[float, float]:
        return 0.01 * self._k(), 10.0 * self._k()

    def _to_vpp(self, v: float) -> float:
        return v * 2 * math.sqrt(2) if self.unit == "VRMS" else v

    def _apply(self, func: str, arg: str) -> None:
        parts = [p.strip() for p in arg.split(",")] if arg.strip() else []
        if len(parts) > 3:
            self.push_error(-108)
            return
        parts += ["DEF"] * (3 - len(parts))
        lo, hi = self.vpp_range()
        f_max = self.MAX_FREQ[func]
        values = []
        for text, (mn, mx, default) in zip(parts, ((1e-6, f_max, 1e3), (lo, hi, 0.1 * self._k()), (None, None, 0.0))):
            if text.upper() in ("DEF", "DEFAULT"):
                values.append(default)
                continue
            v = self.number(text, mn if mn is not None else -self.vmax(), mx if mx is not None else self.vmax())
            if v is None:
                self.push_error(-104)
                return
            values.append(v)
        freq, amp, off = values
        vpp = self._to_vpp(amp)
        error = False
        if not 1e-6 <= freq <= f_max:
            freq, error = min(max(freq, 1e-6), f_max), True
        if not lo - 1e-12 <= vpp <= hi + 1e-12:
            vpp, error = min(max(vpp, lo), hi), True
        room = self.vmax() - vpp / 2
        if abs(off) > room + 1e-12:
            off, error = math.copysign(room, off), True
        if error:
            self.push_error(-222)
        self._set("func", func)
        self._set("freq", freq)
        self._set("vpp", vpp)
        self._set("offset", off)

    def handle(self, header, arg):
        if match(header, "APPLy?"):
            return f'"{self.func} {self.fmt(self.freq)},{self.fmt(self.vpp)},{self.fmt(self.offset)}"'
        for mnemonic, func in (("SINusoid", "SIN"), ("SQUare", "SQU"), ("RAMP", "RAMP")):
            if match(header, f"APPLy:{mnemonic}"):
                self._apply(func, arg)
                return None
        if match(header, "[SOURce:]FUNCtion"):
            f = arg.upper()
            if f not in self.NAMES:
                self.push_error(-104 if f else -109)
                return None
            func = self.NAMES[f]
            self._set("func", func)
            if self.freq > self.MAX_FREQ[func]:
                self._set("freq", self.MAX_FREQ[func])
                self.push_error(-221)
            return None
        if match(header, "[SOURce:]FUNCtion?"):
            return self.func
        if match(header, "[SOURce:]FREQuency"):
            v = self.number(arg, 1e-6, self.MAX_FREQ[self.func])
            if v is None:
                self.push_error(-104 if arg else -109)
            elif not 1e-6 <= v <= self.MAX_FREQ[self.func]:
                self.push_error(-222)
            else:
                self._set("freq", v)
            return None
        if match(header, "[SOURce:]FREQuency?"):
            return self.fmt(self.freq)
        if match(header, "[SOURce:]VOLTage:UNIT"):
            if arg.upper() not in ("VPP", "VRMS"):
                self.push_error(-104)
            else:
                self.unit = arg.upper()
            return None
        if match(header, "[SOURce:]VOLTage:UNIT?"):
            return self.unit
        if match(header, "[SOURce:]VOLTage"):
            lo, hi = self.vpp_range()
            v = self.number(arg, lo, hi)
            if v is None:
                self.push_error(-104 if arg else -109)
                return None
            vpp = self._to_vpp(v)
            if not lo - 1e-12 <= vpp <= hi + 1e-12:
                self.push_error(-222)
                return None
            self._set("vpp", vpp)
            room = self.vmax() - vpp / 2
            if abs(self.offset) > room + 1e-12:          # the offset gives way
                self._set("offset", math.copysign(room, self.offset))
                self.push_error(-221)
            return None
        if match(header, "[SOURce:]VOLTage?"):
            return self.fmt(self.vpp / (2 * math.sqrt(2)) if self.unit == "VRMS" else self.vpp)
        if match(header, "[SOURce:]VOLTage:OFFSet"):
            vmax = self.vmax()
            v = self.number(arg, -vmax, vmax)
            if v is None:
                self.push_error(-104 if arg else -109)
                return None
            lo, _ = self.vpp_range()
            if abs(v) > vmax - lo / 2 + 1e-12:
                self.push_error(-222)
                return None
            self._set("offset", v)
            room = vmax - abs(v)
            if self.vpp / 2 > room + 1e-12:              # p. 184: offset set, amplitude reduced
                self._set("vpp", 2 * room)
                self.push_error(-221)
            return None
        if match(header, "[SOURce:]VOLTage:OFFSet?"):
            return self.fmt(self.offset)
        if match(header, "OUTPut"):
            a = arg.upper()
            if a in ("ON", "1"):
                self._set("output", True)
            elif a in ("OFF", "0"):
                self._set("output", False)
            else:
                self.push_error(-104 if a else -109)
            return None
        if match(header, "OUTPut?"):
            return "1" if self.output else "0"
        if match(header, "OUTPut:LOAD"):
            a = arg.upper()
            if a in ("INF", "INFINITY", "MAX", "MAXIMUM"):
                self.load = 9.9e37
            else:
                v = self.number(a, 1.0, 1e4)
                if v is None:
                    self.push_error(-104 if a else -109)
                elif not 1.0 <= v <= 1e4:
                    self.push_error(-222)
                else:
                    self.load = v
            return None
        if match(header, "OUTPut:LOAD?"):
            return f"{self.load:+.1E}" if self.load > 1e30 else self.fmt(self.load)
        return False


class Dmm34461ASim(ScpiSim):
    """Keysight 34461A (Truevolt Series DMM Operating and Service Guide, SCPI reference):

    - ``CONFigure:VOLTage:DC [range[,res]]`` (and ``*RST``) set the defaults: NPLC 10, autozero
      ON, ``SAMPle:COUNt 1``, ``TRIGger:COUNt 1``.
    - ``[SENSe:]VOLTage[:DC]:NPLC {0.02|0.2|1|10|100|MIN|MAX|DEF}`` (guide p. 195 lists these;
      other values round up to the next one, as the HP/Agilent DMM references describe).
    - ``[SENSe:]VOLTage[:DC]:ZERO:AUTO {OFF|ON|ONCE}`` (guide p. 223): ON measures the zero after
      every reading; OFF uses the last zero and takes a new one after a change of function,
      range or integration time; ONCE takes one zero (at 1 PLC at least) and turns autozero OFF.
    - ``SAMPle:COUNt``, ``TRIGger:COUNt`` 1..1,000,000; readings = product; ``INITiate`` fills the
      reading memory (10,000 readings on the 34461A, the oldest overwritten when full),
      ``FETCh?`` waits for the measurement and returns the memory, ``READ?`` = INIT + FETC?.
    - Integration takes real time: NPLC / line frequency per reading (the DMM measures the line
      frequency itself: ``line_frequency`` 50 or 60 Hz), doubled by autozero ON. ``time_scale``
      < 1 runs faster than real time (tests), ``last_duration`` is the modelled time of the last
      measurement in s.
    """

    IDN = "Keysight Technologies,34461A,MY00000001,A.02.14-02.40-02.14-00.49-01-01"
    NPLC = (0.02, 0.2, 1.0, 10.0, 100.0)
    MEMORY = 10_000

    def __init__(self, source=None, noise: float = 10e-6, seed: int = 5, line_frequency: float = 50.0,
                 time_scale: float = 1.0):
        super().__init__()
        self.source = source or (lambda: 0.0)
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.line_frequency = line_frequency
        self.time_scale = time_scale
        self.last_duration = 0.0
        self.reset()

    def reset(self) -> None:
        self.count, self.trig_count, self.range = 1, 1, "AUTO"
        self.nplc, self.autozero = 10.0, "ON"
        self.zero_pending = True
        self.memory: list[float] = []
        self.done_at: float | None = None

    @staticmethod
    def fmt(v: float) -> str:
        return f"{v:+.8E}"

    def _plc_time(self, nplc: float) -> float:
        return nplc / self.line_frequency

    def measurement_time(self, n: int) -> float:
        """Modelled duration of n readings with the present settings (s)."""
        t = n * self._plc_time(self.nplc)
        if self.autozero == "ON":
            t *= 2                                            # one zero measurement per reading
        elif self.zero_pending:
            t += self._plc_time(max(self.nplc, 1.0))          # the one new zero after a change
        return t

    def _initiate(self) -> None:
        n = self.count * self.trig_count
        duration = self.measurement_time(n)
        if self.autozero == "ONCE":
            self.autozero = "OFF"
        self.zero_pending = False
        self.last_duration = duration
        values = [self.source() + self.rng.normal(0.0, self.noise) for _ in range(n)]
        self.memory = values[-self.MEMORY:]
        self.done_at = _clock.now() + duration * self.time_scale

    def _fetch(self):
        if self.done_at is None:
            self.push_error(-230)
            return None
        wait = self.done_at - _clock.now()
        if wait > 0:
            _clock.sleep(wait)
        return ",".join(self.fmt(v) for v in self.memory)

    def _count(self, arg: str):
        v = self.number(arg, 1, 1e6)
        if v is None:
            self.push_error(-104 if arg else -109)
        elif v != int(v) or not 1 <= v <= 1e6:
            self.push_error(-222)
        else:
            return int(v)
        return None

    def handle(self, header, arg):
        if match(header, "CONFigure:VOLTage:DC") or match(header, "CONFigure:VOLTage"):
            self.reset()
            self.range = arg.split(",")[0].strip() or "AUTO"
            return None
        if match(header, "[SENSe:]VOLTage:DC:NPLCycles") or match(header, "[SENSe:]VOLTage:NPLCycles"):
            a = arg.strip().upper()
            v = 10.0 if a in ("DEF", "DEFAULT") else self.number(a, self.NPLC[0], self.NPLC[-1])
            if v is None:
                self.push_error(-104 if a else -109)
            elif not 0 < v <= self.NPLC[-1]:
                self.push_error(-222)
            else:
                new = next(p for p in self.NPLC if p >= v - 1e-12)
                if new != self.nplc:
                    self.zero_pending = True
                self.nplc = new
            return None
        if match(header, "[SENSe:]VOLTage:DC:NPLCycles?") or match(header, "[SENSe:]VOLTage:NPLCycles?"):
            return self.fmt(self.nplc)
        if match(header, "[SENSe:]VOLTage:DC:ZERO:AUTO") or match(header, "[SENSe:]VOLTage:ZERO:AUTO"):
            a = {"1": "ON", "0": "OFF"}.get(arg.strip().upper(), arg.strip().upper())
            if a not in ("ON", "OFF", "ONCE"):
                self.push_error(-104 if a else -109)
            else:
                self.autozero = a
                self.zero_pending = self.zero_pending or a == "ONCE"
            return None
        if match(header, "[SENSe:]VOLTage:DC:ZERO:AUTO?") or match(header, "[SENSe:]VOLTage:ZERO:AUTO?"):
            return "1" if self.autozero == "ON" else "0"
        if match(header, "SAMPle:COUNt"):
            v = self._count(arg)
            if v is not None:
                self.count = v
            return None
        if match(header, "SAMPle:COUNt?"):
            return f"{self.count:+d}"
        if match(header, "TRIGger:COUNt"):
            v = self._count(arg)
            if v is not None:
                self.trig_count = v
            return None
        if match(header, "TRIGger:COUNt?"):
            return self.fmt(float(self.trig_count))
        if match(header, "INITiate") or match(header, "INITiate:IMMediate"):
            self._initiate()
            return None
        if match(header, "FETCh?"):
            return self._fetch()
        if match(header, "READ?"):
            self._initiate()
            return self._fetch()
        if match(header, "MEASure:VOLTage:DC?"):
            self.reset()
            self._initiate()
            return self._fetch()
        return False
