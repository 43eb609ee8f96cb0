"""Simulated Keyence LK-G3000 (and LK-G5000) controller with an LK-G10 head.

Written from the communication section of the controller's manual as summarised in
DESIGN section 2, not from the driver: CR-terminated ASCII, R0/Q0 modes echoed, M0/M1/M2,
settings SW/SR in Q0 only, ER,<cmd>,<code> on errors, storage AQ/AS/AP/AN/AO.
The head measures the world's beam deflection with 10 nm noise and reports +FFFFFFF /
-FFFFFFF beyond +-1 mm.
"""
from __future__ import annotations

import math

import numpy as np

PERIODS = [20e-6, 50e-6, 100e-6, 200e-6, 500e-6, 1000e-6]
RANGE_MM = 1.0
NOISE_M = 10e-9


class KeyenceLKGSim:
    def __init__(self, world, variant: str = "lkg3000", noise: float = NOISE_M,
                 measure=None):
        self.world = world
        self.variant = variant
        self.noise = noise
        self.measure = measure or (lambda: world.deflection)
        self.mode = "R0"
        self.period_code = 2
        self.averaging = {1: 0, 2: 0}
        self.offset_mm = {1: 0.0, 2: 0.0}
        self.autozero_mm = {1: None, 2: None}
        self.storage_points = 65536
        self.storage_start_t = None
        self.storage_stop_t = None
        self.storage_cleared = True
        self._inbuf = b""
        self.rng = np.random.default_rng(7)

    # --- measurement ------------------------------------------------------------------
    def _value_mm(self, out: int, raw_m: float) -> float:
        v = raw_m * 1e3 + self.offset_mm.get(out, 0.0)
        zero = self.autozero_mm.get(out)
        return v - zero if zero is not None else v

    def _format(self, mm: float) -> str:
        if math.isnan(mm):
            return "XXXXXXXX"
        if mm > RANGE_MM:
            return "+FFFFFFF"
        if mm < -RANGE_MM:
            return "-FFFFFFF"
        return f"{mm:+08.5f}"

    def _sample(self, out: int) -> str:
        self.world.advance()
        avg = 4 ** self.averaging.get(out, 0)
        true = self.measure()
        raw = true + self.rng.normal(0.0, self.noise / math.sqrt(avg)) if abs(true) <= RANGE_MM * 1e-3 else true
        return self._format(self._value_mm(out, raw))

    # --- storage ------------------------------------------------------------------------
    def _stored_count(self) -> int:
        if self.storage_start_t is None:
            return 0
        end = self.storage_stop_t if self.storage_stop_t is not None else self.world.now()
        return int(min(self.storage_points, (end - self.storage_start_t) / PERIODS[self.period_code]))

    def _stored(self, start: int, count: int) -> list[str]:
        self.world.advance()
        t = self.storage_start_t + (start + np.arange(count)) * PERIODS[self.period_code]
        d = self.world.deflection_at(t) + self.rng.normal(0.0, self.noise, count)
        return [self._format(self._value_mm(1, v)) for v in d]

    # --- protocol -----------------------------------------------------------------------
    def feed(self, data: bytes) -> bytes:
        self._inbuf += data
        out = b""
        while b"\r" in self._inbuf:
            line, self._inbuf = self._inbuf.split(b"\r", 1)
            out += self.handle(line.decode("ascii", "replace").strip("\n")).encode() + b"\r"
        return out

    def handle(self, line: str) -> str:
        f = line.split(",")
        head = f[0]
        err = lambda code: f"ER,{head},{code}"
        if head in ("R0", "Q0"):
            if len(f) != 1:
                return err("21")
            self.mode = head
            return head
        measuring = {"M0", "M1", "M2", "MS", "MA", "V1", "V2", "W1", "W2", "VS", "WS",
                     "AQ", "AS", "AP", "AN", "AO"}
        settings = {"SW", "SR", "VR"}
        if head in settings and self.mode != "Q0":
            return err("01")
        if head in measuring and self.mode != "R0":
            return err("01")
        try:
            if self.variant == "lkg3000":
                return self._lkg3000(head, f, err)
            return self._lkg5000(head, f, err)
        except (ValueError, IndexError):
            return err("22")

    def _lkg3000(self, head, f, err):
        if head == "M0":
            return f"M0,{self._sample(1)},{self._sample(2)}" if len(f) == 1 else err("21")
        if head in ("M1", "M2"):
            return f"{head},{self._sample(int(head[1]))}" if len(f) == 1 else err("21")
        if head in ("V1", "V2"):
            out = int(head[1])
            self.world.advance()
            self.autozero_mm[out] = self._value_mm(out, self.measure()) if self.autozero_mm[out] is None \
                else self.autozero_mm[out] + self._value_mm(out, self.measure())
            return head
        if head in ("W1", "W2"):
            self.autozero_mm[int(head[1])] = None
            return head
        return self._common(head, f, err)

    def _lkg5000(self, head, f, err):
        if head == "MS":
            if len(f) != 2:
                return err("61")
            out = int(f[1])
            if out not in (1, 2):
                return err("62")
            return f"MS,{out:02d},{self._sample(out)}"
        if head == "MA":
            return "MA," + ",".join(self._sample(o) for o in (1, 2))
        if head in ("VS", "WS"):
            out = int(f[1])
            self.world.advance()
            self.autozero_mm[out] = self._value_mm(out, self.measure()) if head == "VS" else None
            return f"{head},{out:02d}"
        return self._common(head, f, err)

    def _common(self, head, f, err):
        if head == "SW":
            item = f[1]
            if item == "CA":
                code = int(f[2])
                if not 0 <= code <= 5:
                    return err("22")
                self.period_code = code
            elif item == "OC":
                if len(f) != 5:
                    return err("21")
                code = int(f[4])
                if not 0 <= code <= 6:
                    return err("22")
                self.averaging[int(f[2])] = code
            elif item == "OF":
                if len(f) != 4:
                    return err("21")
                self.offset_mm[int(f[2])] = float(f[3])
            elif item == "CI":
                if len(f) != 5:
                    return err("21")
                points = int(f[3])
                if not 1 <= points <= 65536:
                    return err("22")
                self.storage_points = points
            else:
                return err("22")
            return f"SW,{item}"
        if head == "SR":
            item = f[1]
            if item == "CA":
                return f"SR,CA,{self.period_code}"
            if item == "OF":
                return f"SR,OF,{int(f[2])},{self.offset_mm[int(f[2])]:+08.4f}"
            if item == "OC":
                return f"SR,OC,{int(f[2])},0,{self.averaging[int(f[2])]}"
            return err("22")
        if head == "VR":
            out = int(f[1])
            self.autozero_mm[out] = None
            self.offset_mm[out] = 0.0
            return "VR"
        if head == "AQ":
            self.storage_start_t = self.storage_stop_t = None
            return "AQ"
        if head == "AS":
            self.storage_start_t = self.world.now()
            self.storage_stop_t = None
            return "AS"
        if head == "AP":
            if self.storage_start_t is not None and self.storage_stop_t is None:
                self.storage_stop_t = self.world.now()
            return "AP"
        if head == "AN":
            storing = int(self.storage_start_t is not None and self.storage_stop_t is None
                          and self._stored_count() < self.storage_points)
            return f"AN,{storing},{self._stored_count()}"
        if head == "AO":
            count = self._stored_count()
            if len(f) == 2:
                start, n = 0, count
            elif len(f) == 4:
                start, n = int(f[2]), int(f[3])
                if start + n > count:
                    return err("22")
            else:
                return err("21")
            if n == 0:
                return "AO"
            return "AO," + ",".join(self._stored(start, n))
        return err("00")
