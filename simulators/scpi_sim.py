"""Simulated SCPI instruments over TCP (port 5025 style), written from the 33220A user's
guide and the SCPI standard as summarised in DESIGN section 2, not from the drivers:
case-insensitive headers in short or long form, ';'-separated commands, a real error queue
(SYST:ERR? pops the oldest; ``+0,"No error"`` when empty; 20 entries, then -350).

- Agilent33220ASim: function, frequency, amplitude (Vpp/Vrms), offset, output, load.
- Dmm34461ASim: CONF:VOLT:DC, READ?, MEAS:VOLT:DC?, SAMP:COUN.
"""
from __future__ import annotations

import math
import time

import numpy as np

NO_ERROR = '+0,"No error"'
ERRORS = {-100: "Command error", -102: "Syntax error", -104: "Data type error",
          -108: "Parameter not allowed", -109: "Missing parameter", -113: "Undefined header",
          -221: "Settings conflict", -222: "Data out of range", -350: "Queue overflow"}


def _node(word: str, mnemonic: str) -> bool:
    """SCPI keyword match: the short form is the mnemonic's upper-case letters."""
    short = "".join(c for c in mnemonic if c.isupper() or c.isdigit())
    w = word.upper()
    return w == short or w == mnemonic.upper()


def match(header: str, pattern: str) -> bool:
    """``pattern`` like 'VOLTage:OFFSet?' with optional leading '[SOURce:]'."""
    optional = pattern.startswith("[")
    pat = pattern.replace("[SOURce:]", "")
    hq, pq = header.endswith("?"), pat.endswith("?")
    if hq != pq:
        return False
    hn = header.rstrip("?").lstrip(":").split(":")
    pn = pat.rstrip("?").split(":")
    if optional and len(hn) == len(pn) + 1 and _node(hn[0], "SOURce"):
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
    IDN = "Agilent Technologies,33220A,MY44000001,2.02-2.02-22-2"
    MAX_FREQ = {"SIN": 20e6, "SQU": 20e6, "RAMP": 200e3}

    def __init__(self):
        super().__init__()
        self.reset()
        self.changes: list[tuple[float, str, object]] = []

    def reset(self) -> None:
        self.func, self.freq, self.vpp, self.offset = "SIN", 1e3, 0.1, 0.0
        self.unit, self.output, self.load = "VPP", False, 50.0

    def _set(self, key, value):
        setattr(self, key, value)
        self.changes.append((time.monotonic(), key, value))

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

    def handle(self, header, arg):
        if match(header, "[SOURce:]FUNCtion"):
            f = arg.upper()
            names = {"SIN": "SIN", "SINUSOID": "SIN", "SQU": "SQU", "SQUARE": "SQU", "RAMP": "RAMP"}
            if f not in names:
                self.push_error(-104 if f else -109)
                return None
            if self.freq > self.MAX_FREQ[names[f]]:
                self.push_error(-221)
                return None
            self._set("func", names[f])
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
        hi_z = self.load > 1e30
        vmax = 20.0 if hi_z else 10.0
        if match(header, "[SOURce:]VOLTage"):
            v = self.number(arg, 0.01, vmax)
            if v is None:
                self.push_error(-104 if arg else -109)
                return None
            vpp = v * 2 * math.sqrt(2) if self.unit == "VRMS" else v
            lim = 10.0 if hi_z else 5.0
            if not 0.01 - 1e-12 <= vpp <= vmax or abs(self.offset) + vpp / 2 > lim + 1e-12:
                self.push_error(-222)
            else:
                self._set("vpp", vpp)
            return None
        if match(header, "[SOURce:]VOLTage?"):
            return self.fmt(self.vpp / (2 * math.sqrt(2)) if self.unit == "VRMS" else self.vpp)
        if match(header, "[SOURce:]VOLTage:OFFSet"):
            v = self.number(arg, -5.0, 5.0)
            lim = 10.0 if hi_z else 5.0
            if v is None:
                self.push_error(-104 if arg else -109)
            elif abs(v) + self.vpp / 2 > lim + 1e-12:
                self.push_error(-222)
            else:
                self._set("offset", v)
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
            if a in ("INF", "INFINITY"):
                self.load = 9.9e37
            else:
                v = self.number(a, 1.0, 1e4)
                if v is None:
                    self.push_error(-104)
                elif not 1.0 <= v <= 1e4:
                    self.push_error(-222)
                else:
                    self.load = v
            return None
        if match(header, "OUTPut:LOAD?"):
            return f"{self.load:+.1E}" if self.load > 1e30 else self.fmt(self.load)
        return False


class Dmm34461ASim(ScpiSim):
    IDN = "Keysight Technologies,34461A,MY00000001,A.02.14-02.40-02.14-00.49-01-01"

    def __init__(self, source=None, noise: float = 10e-6, seed: int = 5):
        super().__init__()
        self.source = source or (lambda: 0.0)
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        self.count, self.range = 1, "AUTO"

    def _reading(self) -> str:
        time.sleep(0.002)           # an integration time
        return self.fmt(self.source() + self.rng.normal(0.0, self.noise))

    def handle(self, header, arg):
        if match(header, "CONFigure:VOLTage:DC"):
            self.range = arg or "AUTO"
            return None
        if match(header, "SAMPle:COUNt"):
            v = self.number(arg, 1, 1e6)
            if v is None or v != int(v) or not 1 <= v <= 1e6:
                self.push_error(-222 if v is not None else -104)
            else:
                self.count = int(v)
            return None
        if match(header, "SAMPle:COUNt?"):
            return f"{self.count:+d}"
        if match(header, "READ?") or match(header, "MEASure:VOLTage:DC?"):
            return ",".join(self._reading() for _ in range(self.count))
        return False
