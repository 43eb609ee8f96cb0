"""Simulated PI E-816 (GCS 1) on a pty: MOV/MOV?/POS?/ONT?/SVO/SVO?/SVA/SVA?/VOL?/OVF?/
ERR?/*IDN?. Closed-loop moves settle in a few ms; open-loop SVA sets the voltage and the
stage follows its stroke per volt. Unknown commands: no reply, error 2. Written from the
GCS 1 command list in DESIGN section 2, not from the driver."""
from __future__ import annotations

import re

import numpy as np

_NUM = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


class PIE816Sim:
    IDN = "(c)2008 Physik Instrumente (PI) GmbH & Co. KG, E-816, 0,  V1.2"

    def __init__(self, world=None, travel_um=(0.0, 100.0), um_per_volt=100.0 / 100.0, settle=0.005,
                 seed=11):
        self.world = world
        self.travel = travel_um
        self.k = um_per_volt
        self.settle = settle
        self.servo = False
        self.target = 0.0
        self.volts = 0.0
        self.error = 0
        self._t_move = -1.0
        self._start = 0.0
        self._inbuf = b""
        self.rng = np.random.default_rng(seed)
        import time as _time
        self._clock = _time.monotonic

    def _pos(self) -> float:
        if not self.servo:
            return self.volts * self.k
        dt = self._clock() - self._t_move
        if dt >= self.settle:
            return self.target
        return self._start + (self.target - self._start) * dt / self.settle

    def feed(self, data: bytes) -> bytes:
        self._inbuf += data
        out = b""
        while b"\n" in self._inbuf:
            line, self._inbuf = self._inbuf.split(b"\n", 1)
            r = self.handle(line.decode("ascii", "replace").strip())
            if r is not None:
                out += (r + "\n").encode()
        return out

    def _err(self, code):
        if self.error == 0:
            self.error = code

    def handle(self, line: str):
        if not line:
            return None
        parts = line.split()
        cmd, args = parts[0].upper(), parts[1:]
        if cmd == "*IDN?":
            return self.IDN
        if cmd == "ERR?":
            code, self.error = self.error, 0
            return str(code)
        if cmd.endswith("?"):
            if args != ["A"]:
                self._err(15 if args else 1)
                return None
            value = {"POS?": lambda: f"{self._pos() + self.rng.normal(0, 1e-3):.4f}",
                     "MOV?": lambda: f"{self.target:.4f}",
                     "ONT?": lambda: str(int(self.servo and abs(self._pos() - self.target) < 1e-9)),
                     "SVO?": lambda: str(int(self.servo)),
                     "SVA?": lambda: f"{self.volts:.4f}", "VOL?": lambda: f"{self._volts():.4f}",
                     "OVF?": lambda: str(int(self.servo and not -20 <= self.target / self.k <= 120))}.get(cmd)
            if value is None:
                self._err(2)
                return None
            return f"A={value()}"
        if cmd in ("MOV", "SVO", "SVA"):
            if len(args) != 2:
                self._err(1)
                return None
            if args[0] != "A":
                self._err(15)
                return None
            if not _NUM.match(args[1]):
                self._err(1)
                return None
            v = float(args[1])
            if cmd == "SVO":
                if v not in (0, 1):
                    self._err(17)
                    return None
                self.servo = bool(v)
                if self.servo:
                    self._start = self.target = self.volts * self.k
                    self._t_move = self._clock()
                else:
                    self.volts = self._pos() / self.k
                return None
            if cmd == "MOV":
                if not self.servo:
                    self._err(5)
                    return None
                if not self.travel[0] <= v <= self.travel[1]:
                    self._err(7)
                    return None
                self._start, self.target, self._t_move = self._pos(), v, self._clock()
                return None
            if self.servo:
                self._err(5)
                return None
            if not -20.0 <= v <= 120.0:
                self._err(17)
                return None
            self.volts = v
            return None
        self._err(2)
        return None

    def _volts(self) -> float:
        return self._pos() / self.k if self.servo else self.volts
