"""Simulated Newport SMC100CC controller with a linear stage, written from the manual
(Newport SMC100CC & SMC100PP User's Manual EDH0206En2042 04/16, sec. 6.3 command syntax and
sec. 6.5 command set), not from the driver.

Wire: ASCII lines ended by CR LF; ``nnAAxx`` (address 1-31, two-letter command, optional value
or ``?``), blanks ignored anywhere, upper or lower case. Set commands are silent; queries
answer ``nnAAvalue`` CR LF. A line for another address is ignored. Errors are memorised and
read with ``TE`` (a letter, ``@`` none; reading clears it).

State machine (TS states): power-up NOT REFERENCED from RESET (0A); ``OR`` -> HOMING (1E) ->
READY from HOMING (32); ``PA``/``PR`` in READY -> MOVING (28) -> READY from MOVING (33); ``ST``
ends a move at once (READY from MOVING) or a home search (NOT REFERENCED from HOMING, 0B).
Errors: unknown command A; missing / out-of-range parameter C; PA beyond the software limits
C (assumed; the manual's G is for PR); move while NOT REFERENCED H; OR while homing E; move
while HOMING L. ``RS`` resets to 0A.
"""
from __future__ import annotations

import math
import re

from capillab import clock as _clock

from .kinematics import Axis

_LINE = re.compile(r"^(\d{1,2})([A-Z]{2})(.*)$")
_VALUE = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


class NewportSMC100Sim:
    def __init__(self, axis: Axis, address: int = 1, unit: float = 1e-3, stage: str = "TRA12CC",
                 home_position: float = 0.0, home_time: float = 0.05, name: str = "smc100"):
        self.axis = axis
        self.address = address
        self.unit = unit
        self.stage = stage
        self.name = name
        self.home_position = home_position
        self.home_time = home_time
        self.state = "0A"
        self.error = "@"
        self.positioner_error = 0
        self._home_done = 0.0
        self._buf = b""
        self.commands: list[str] = []
        axis.referenced = False

    # --- wire ---------------------------------------------------------------------------
    def feed(self, data: bytes) -> bytes:
        out = b""
        self._buf += data
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            reply = self.handle(line.decode("latin-1").rstrip("\r"))
            if reply is not None:
                out += reply.encode("latin-1") + b"\r\n"
        return out

    def handle(self, line: str) -> str | None:
        text = line.replace(" ", "").replace("\t", "").upper()
        if not text:
            return None
        m = _LINE.match(text)
        if not m:
            self.error = "A"
            return None
        if int(m.group(1)) != self.address:
            return None
        cmd, arg = m.group(2), m.group(3)
        self.commands.append(cmd + arg)
        self._update()
        method = getattr(self, f"_c_{cmd}", None)
        if method is None:
            self.error = "A"
            return None
        value = method(arg)
        return None if value is None else f"{self.address}{cmd}{value}"

    # --- state --------------------------------------------------------------------------
    def _t(self) -> float:
        return _clock.now()

    def _update(self) -> None:
        t = self._t()
        if self.state == "1E" and t >= self._home_done:
            self.axis.move(t, self.home_position)
            self.axis.halt(t)
            self.axis.referenced = True
            self.state = "32"
        elif self.state == "28" and not self.axis.moving(t):
            self.state = "33"

    def _number(self, arg: str) -> float | None:
        if not _VALUE.match(arg):
            self.error = "C"
            return None
        v = float(arg)
        if not math.isfinite(v):
            self.error = "C"
            return None
        return v

    def _ready(self) -> bool:
        if self.state.startswith("0") or self.state in ("10", "11"):
            self.error = "H"
            return False
        if self.state == "1E":
            self.error = "L"
            return False
        if self.state == "28":
            return True               # a new target while moving is accepted
        return self.state in ("32", "33", "34", "35")

    def _go(self, target_m: float) -> None:
        self.axis.move(self._t(), target_m)
        self.state = "28" if self.axis.moving(self._t()) else "33"

    # --- commands -----------------------------------------------------------------------
    def _c_VE(self, arg):
        return " SMC_CC Controller-driver version 3.0.0 (simulated)"

    def _c_ID(self, arg):
        return f"{self.stage}_SIM" if arg == "?" else self._set_error("C")

    def _c_TS(self, arg):
        return f"{self.positioner_error:04X}{self.state}"

    def _c_TE(self, arg):
        e, self.error = self.error, "@"
        return e

    def _c_TP(self, arg):
        return f"{self.axis.position(self._t()) / self.unit:.6f}"

    def _c_SL(self, arg):
        if arg == "?":
            return f"{self.axis.low / self.unit:.6f}"
        v = self._number(arg)
        if v is not None:
            self.axis.low = v * self.unit
        return None

    def _c_SR(self, arg):
        if arg == "?":
            return f"{self.axis.high / self.unit:.6f}"
        v = self._number(arg)
        if v is not None:
            self.axis.high = v * self.unit
        return None

    def _c_VA(self, arg):
        if arg == "?":
            return f"{self.axis.velocity / self.unit:.6f}"
        v = self._number(arg)
        if v is not None:
            if v <= 0:
                self.error = "C"
            else:
                self.axis.velocity = v * self.unit
        return None

    def _c_OR(self, arg):
        if self.state == "1E":
            self.error = "E"
            return None
        if not (self.state.startswith("0") or self.state in ("10", "11")):
            self.error = "K"           # OR only from NOT REFERENCED (manual, OR usage table)
            return None
        self.state = "1E"
        self._home_done = self._t() + self.home_time
        return None

    def _c_PA(self, arg):
        if arg == "?":
            return f"{self.axis.target() / self.unit:.6f}"
        v = self._number(arg)
        if v is None or not self._ready():
            return None
        target = v * self.unit
        if not self.axis.low - 1e-12 <= target <= self.axis.high + 1e-12:
            self.error = "C"
            return None
        self._go(target)
        return None

    def _c_PR(self, arg):
        v = self._number(arg)
        if v is None or not self._ready():
            return None
        target = self.axis.target() + v * self.unit
        if not self.axis.low - 1e-12 <= target <= self.axis.high + 1e-12:
            self.error = "G"
            return None
        self._go(target)
        return None

    def _c_ST(self, arg):
        t = self._t()
        if self.state == "28":
            self.axis.halt(t)
            self.state = "33"
        elif self.state == "1E":
            self.state = "0B"
        return None

    def _c_RS(self, arg):
        self.axis.halt(self._t())
        self.axis.referenced = False
        self.state = "0A"
        self.error = "@"
        return None

    def _set_error(self, code):
        self.error = code
        return None
