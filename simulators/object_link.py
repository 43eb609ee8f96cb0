"""Serving the simulated instruments that have no wire protocol of their own (the side cameras,
the buffered analog-input card) to a driver in another process, so that the bench file a
served bench prints (``capillab sim serve``) reaches every instrument of the bench.

Real cameras and DAQ cards speak vendor SDKs (GenICam, NI-DAQmx), not a byte protocol a
simulator could serve; this is capillab's own small link, written down here for the simulated
side (the driver side, drivers/in_process.py, is written from the same description):

Requests are ASCII lines ending in LF. Each reply is one header line, ``OK <json>`` or
``ERR <json>`` (``{"kind": "timeout" | "connection" | "value", "message": ...}``), followed by
``bytes`` binary bytes when the header names them (little-endian arrays).

=====================  ==========================================================================
``*IDN?``              ``OK {"identity": {...}}``
``GRAB``               ``OK {"shape": [h, w], "timestamp": t, "pixel_size": p, "index": i,
                       "meta": {...}, "bytes": n}`` + n bytes of float32 grey levels, row major
``START rate block``   ``OK {}``: start a buffered acquisition (S/s, samples per block)
``READ timeout``       ``OK {"t0": t, "rate": r, "shape": [channels, n], "channels": [...],
                       "bytes": n}`` + n bytes of float64 volts, channel major
``READ1``              ``OK {"values": [...]}``: one immediate sample of every channel
``STOP``               ``OK {}``
=====================  ==========================================================================

Times (``timestamp``, ``t0``) are the serving process's monotonic clock, which on Linux is the
machine's CLOCK_MONOTONIC and so the client's too: served benches listen on 127.0.0.1.
"""
from __future__ import annotations

import json
import math

import numpy as np


def _plain(value):
    """JSON for the frames' truth dicts (numpy scalars and arrays, tuples)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    return str(value)


def _ok(header: dict, payload: bytes = b"") -> bytes:
    if payload:
        header = {**header, "bytes": len(payload)}
    return b"OK " + json.dumps(header).encode() + b"\n" + payload


def _err(kind: str, message: str) -> bytes:
    return b"ERR " + json.dumps({"kind": kind, "message": message}).encode() + b"\n"


class ObjectLink:
    """``feed(bytes) -> bytes`` (simulators/server.py) for a simulated camera or input card."""

    def __init__(self, instrument, name: str):
        self.instrument, self.name = instrument, name
        self._buf = b""

    def feed(self, data: bytes) -> bytes:
        self._buf += data
        out = b""
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            out += self._handle(line.decode("ascii", "replace").strip())
        return out

    def _handle(self, line: str) -> bytes:
        word, *args = line.split()
        word = word.upper() if word else ""
        inst = self.instrument
        try:
            if word == "*IDN?":
                return _ok({"identity": _plain(inst.identity())})
            if word == "GRAB":
                f = inst.grab()
                img = np.ascontiguousarray(f.image, dtype="<f4")
                return _ok({"shape": list(img.shape), "timestamp": f.timestamp, "pixel_size": f.pixel_size,
                            "index": int(f.index), "meta": _plain(f.meta)}, img.tobytes())
            if word == "START" and len(args) == 2:
                inst.start(float(args[0]), int(args[1]))
                return _ok({})
            if word == "READ" and len(args) == 1:
                b = inst.read_block(timeout=float(args[0]))
                data = np.ascontiguousarray(b.data, dtype="<f8")
                return _ok({"t0": b.t0, "rate": b.rate, "shape": list(data.shape),
                            "channels": list(b.channels)}, data.tobytes())
            if word == "READ1":
                return _ok({"values": [float(v) for v in inst.read()]})
            if word == "STOP":
                inst.stop()
                return _ok({})
        except TimeoutError as exc:
            return _err("timeout", str(exc))
        except ConnectionError as exc:
            return _err("connection", str(exc))
        except (ValueError, RuntimeError, AttributeError) as exc:
            return _err("value", f"{type(exc).__name__}: {exc}")
        return _err("value", f"unknown request {line!r}")
