"""Simulated PI GCS 2.0 controller: C-863 Mercury (M-126 stage) or E-709 (P-528 stage).

Written from the GCS 2.0 command reference as summarised in DESIGN section 2, not from the
driver. LF-terminated ASCII; multi-line replies put a space before every LF but the last;
set commands are silent and an error is latched for ERR? (reading clears it); an unknown
command gets no reply and sets error 2. Single bytes 0x05, 0x07 and 0x18 are handled
wherever they appear in the stream. Moves take time in the world (ONT? false until
arrival); FRF runs a reference move; MOV before referencing or with servo off gives
error 5, beyond the soft limits error 7; STP and #24 stop and set error 10.
"""
from __future__ import annotations

import math
import re

MODELS = {
    "C-863": {"idn": "(c)2015 Physik Instrumente (PI) GmbH & Co. KG, C-863.11, 0115500000, 01.010",
              "axes": ["1"], "unit": 1e-3, "needs_reference": True, "stage": "M-126.PD1"},
    "E-709": {"idn": "(c)2016 Physik Instrumente (PI) GmbH & Co. KG, E-709, 0116000000, 02.000",
              "axes": ["A"], "unit": 1e-6, "needs_reference": False, "stage": "P-528.ZCD"},
}

COMMANDS = ["*IDN?", "CSV?", "ERR?", "FRF", "FRF?", "HLP?", "HLT", "HPA?", "MOV", "MOV?", "MVR",
            "ONT?", "POS?", "SAI?", "STP", "SVO", "SVO?", "TMN?", "TMX?", "VEL", "VEL?", "#5",
            "#7", "#24"]
PARAMETERS = [
    "0x7000000=0\t1\tINT\tMotorcontroller\tServo mode at power-up",
    "0x15=0\t1\tFLOAT\tMotorcontroller\tMaximum travel in positive direction",
    "0x30=0\t1\tFLOAT\tMotorcontroller\tMaximum travel in negative direction",
    "0x49=0\t1\tFLOAT\tMotorcontroller\tClosed-loop velocity",
]

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


class PIGCSSim:
    def __init__(self, world, axis_obj, model: str = "C-863", address: int = 1,
                 reference_position: float | None = None):
        self.world = world
        self.axis = axis_obj
        self.spec = MODELS[model]
        self.model = model
        self.address = address
        self.unit = self.spec["unit"]
        self.name = self.spec["axes"][0]
        self.error = 0
        self.reference_position = reference_position
        self._referencing = False
        self._inbuf = b""
        self.waves: dict[int, dict] = {}
        self.wave_gen = {"table": 1, "cycles": 0, "rate": 1, "running": False, "t0": 0.0}
        self.servo_cycle = {"E-709": 50e-6}.get(model, 50e-6)
        if not self.spec["needs_reference"]:
            self.axis.referenced = True

    # --- wire ---------------------------------------------------------------------------
    def feed(self, data: bytes) -> bytes:
        out = b""
        for byte in data:
            if byte == 0x05:
                out += self._moving_mask()
            elif byte == 0x07:
                out += (b"\xb0" if self._busy() else b"\xb1") + b"\n"
            elif byte == 0x18:
                self._stop()
            else:
                self._inbuf += bytes([byte])
        while b"\n" in self._inbuf:
            line, self._inbuf = self._inbuf.split(b"\n", 1)
            out += self.handle_line(line.decode("ascii", "replace").strip("\r"))
        return out

    def handle_line(self, line: str) -> bytes:
        prefix = ""
        m = re.match(r"^(\d+) (\d+ )?(.*)$", line)
        if m and not _NUMBER.match(line.strip()):
            target = int(m.group(1))
            if target != self.address:
                return b""
            prefix = f"0 {self.address} "
            line = m.group(3)          # the optional second number is the sender's address
        reply = self.handle(line.strip())
        if reply is None:
            return b""
        lines = reply if isinstance(reply, list) else [reply]
        return (" \n".join(prefix + x for x in lines) + "\n").encode("latin-1")

    # --- state --------------------------------------------------------------------------
    def _t(self) -> float:
        self.world.advance()
        return self.world.t

    def _busy(self) -> bool:
        return self.axis.moving(self._t())

    def _moving_mask(self) -> bytes:
        return f"{1 if self._busy() else 0:X}\n".encode()

    def _set_error(self, code: int) -> None:
        if self.error == 0:
            self.error = code

    def _stop(self) -> None:
        self.axis.halt(self._t())
        self._set_error(10)

    def _axes(self, args, allow_empty=True):
        if not args:
            return [self.name] if allow_empty else None
        for a in args:
            if a != self.name:
                self._set_error(15)
                return None
        return args

    def _pairs(self, args):
        if len(args) == 0 or len(args) % 2:
            self._set_error(24)
            return None
        pairs = []
        for a, v in zip(args[::2], args[1::2]):
            if a != self.name:
                self._set_error(15)
                return None
            if not _NUMBER.match(v):
                self._set_error(1)
                return None
            pairs.append((a, float(v)))
        return pairs

    # --- wave generator -------------------------------------------------------------------
    def _wave_running(self, t: float) -> bool:
        g = self.wave_gen
        if not g["running"]:
            return False
        if g["cycles"] > 0:
            w = self.waves[g["table"]]
            if t - g["t0"] >= g["cycles"] * w["length"] * self.servo_cycle * g["rate"]:
                return False
        return True

    def _wave_position(self, t: float) -> float | None:
        """Axis position (m) while the generator runs: SIN_P starts at its minimum."""
        if not self._wave_running(t):
            return None
        g, w = self.wave_gen, self.waves[self.wave_gen["table"]]
        period = w["length"] * self.servo_cycle * g["rate"]
        phase = 2 * math.pi * (t - g["t0"]) / period
        return (w["offset"] + 0.5 * w["amp"] * (1 - math.cos(phase))) * self.unit

    # --- commands -----------------------------------------------------------------------
    def handle(self, line: str):
        if not line:
            return None
        parts = line.split()
        cmd, args = parts[0].upper(), parts[1:]
        t = self._t()
        ax = self.axis
        if self._referencing and not ax.moving(t):
            self._referencing = False
            ax.referenced = True
        if cmd == "*IDN?":
            return self.spec["idn"]
        if cmd == "CSV?":
            return "2.0"
        if cmd == "ERR?":
            code, self.error = self.error, 0
            return str(code)
        if cmd == "SAI?":
            return list(self.spec["axes"])
        if cmd == "HLP?":
            return ["The following commands are valid:"] + [f"{c}" for c in COMMANDS] + ["end of help"]
        if cmd == "HPA?":
            return ["The following parameters are valid:"] + PARAMETERS + ["end of help"]
        if cmd in ("POS?", "MOV?", "ONT?", "SVO?", "FRF?", "VEL?", "TMN?", "TMX?"):
            axes = self._axes(args)
            if axes is None:
                return None
            u = self.unit
            value = {
                "POS?": lambda: f"{ax.position(t) / u:.7f}",
                "MOV?": lambda: f"{ax.target() / u:.7f}",
                "ONT?": lambda: str(int(not ax.moving(t))),
                "SVO?": lambda: str(int(ax.servo)),
                "FRF?": lambda: str(int(ax.referenced)),
                "VEL?": lambda: f"{ax.velocity / u:.7f}",
                "TMN?": lambda: f"{ax.low / u:.7f}",
                "TMX?": lambda: f"{ax.high / u:.7f}",
            }[cmd]
            return [f"{a}={value()}" for a in axes]
        if cmd == "SVO":
            pairs = self._pairs(args)
            if pairs:
                for _, v in pairs:
                    if v not in (0, 1):
                        self._set_error(17)
                        return None
                    ax.servo = bool(v)
                    if not ax.servo:
                        ax.halt(t)
            return None
        if cmd == "FRF" and self.spec["needs_reference"]:
            axes = self._axes(args)
            if axes is None:
                return None
            if not ax.servo:
                self._set_error(5)
                return None
            ref = self.reference_position if self.reference_position is not None else ax.position(t)
            ax.referenced = False
            ax.move(t, ref)
            ax._duration += 0.2   # the switch search itself
            self._referencing = True
            return None
        if cmd in ("MOV", "MVR"):
            pairs = self._pairs(args)
            if not pairs:
                return None
            (_, v), = pairs
            if not ax.servo or not ax.referenced:
                self._set_error(5)
                return None
            target = v * self.unit if cmd == "MOV" else ax.target() + v * self.unit
            if not (ax.low - 1e-12 <= target <= ax.high + 1e-12):
                self._set_error(7)
                return None
            ax.move(t, target)
            return None
        if cmd == "VEL":
            pairs = self._pairs(args)
            if pairs:
                (_, v), = pairs
                if v <= 0 or v * self.unit > 50e-3:
                    self._set_error(17)
                    return None
                ax.velocity = v * self.unit
            return None
        if cmd in ("WAV", "WSL", "WGC", "WTR", "WGO", "WGO?") and self.model == "C-863":
            self._set_error(2)
            return None
        if cmd == "WAV":
            # WAV <table> X SIN_P <seglength> <amp> <offset> <wavelength> <start> <centre>
            if len(args) != 9 or args[1] != "X" or args[2] != "SIN_P":
                self._set_error(24 if len(args) != 9 else 1)
                return None
            try:
                table, seg, amp, off, length = int(args[0]), int(args[3]), float(args[4]), float(args[5]), int(args[6])
            except ValueError:
                self._set_error(1)
                return None
            if not (1 <= table <= 4 and 8 <= length <= 8192 and seg == length):
                self._set_error(17)
                return None
            lo, hi = ax.low / self.unit, ax.high / self.unit
            if off < lo - 1e-9 or off + amp > hi + 1e-9:
                self._set_error(7)
                return None
            self.waves[table] = {"amp": amp, "offset": off, "length": length}
            return None
        if cmd in ("WSL", "WGC", "WTR"):
            try:
                vals = [int(float(a)) for a in args]
            except ValueError:
                self._set_error(1)
                return None
            if (cmd == "WTR" and len(vals) != 3) or (cmd != "WTR" and len(vals) != 2) or vals[0] != 1:
                self._set_error(24 if vals and vals[0] == 1 else 15)
                return None
            key = {"WSL": "table", "WGC": "cycles", "WTR": "rate"}[cmd]
            if cmd == "WSL" and vals[1] not in self.waves:
                self._set_error(17)
                return None
            self.wave_gen[key] = max(vals[1], 1) if cmd == "WTR" else vals[1]
            return None
        if cmd == "WGO":
            if len(args) != 2 or args[0] != "1":
                self._set_error(24)
                return None
            start = args[1] != "0"
            if start and (not ax.servo or self.wave_gen["table"] not in self.waves):
                self._set_error(5)
                return None
            self.wave_gen.update(running=start, t0=t)
            if start:
                ax.wave = self._wave_position
            else:
                ax.wave = None
                ax.halt(t)
            return None
        if cmd == "WGO?":
            return [f"1={int(self._wave_running(t))}"]
        if cmd == "HLT":
            if self._axes(args) is not None:
                ax.halt(t)
                self._set_error(10)
            return None
        if cmd == "STP":
            self._stop()
            return None
        self._set_error(2)
        return None
