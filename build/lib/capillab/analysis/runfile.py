"""Reading run files (docs/run-file.md) without the recorder: plain h5py, SWMR-tolerant."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np


class RunFileError(Exception):
    """The file is missing, is not HDF5 or is not a capillab run file."""


@dataclass
class Stream:
    name: str
    time: np.ndarray
    value: np.ndarray
    units: str
    rate: float


@dataclass
class Event:
    time: float
    kind: str
    cycle: int
    detail: str


@dataclass
class Run:
    path: Path
    attrs: dict
    streams: dict[str, Stream] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    results: dict | None = None

    @property
    def status(self) -> str:
        return self.attrs.get("status", "unknown")

    @property
    def protocol(self) -> str:
        return self.attrs.get("protocol", "")

    def meta(self, key: str, default=None):
        """A root attribute, decoded from JSON where it was stored as JSON."""
        value = self.attrs.get(key, default)
        if isinstance(value, str):
            try:
                return json.loads(value)
            except ValueError:
                return value
        return value

    def events_of(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.kind == kind]


def _attr(v):
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_run(path: str | Path) -> Run:
    p = Path(path)
    if not p.exists():
        raise RunFileError(f"{p}: no such file")
    try:
        f = h5py.File(p, "r", swmr=True)
    except OSError:
        try:
            f = h5py.File(p, "r")
        except OSError as exc:
            raise RunFileError(f"{p}: not a readable HDF5 file ({exc})") from None
    with f:
        attrs = {k: _attr(v) for k, v in f.attrs.items()}
        if attrs.get("format") != "capillab-run":
            raise RunFileError(f"{p}: not a capillab run file (no format='capillab-run' attribute)")
        run = Run(p, attrs)
        for name, grp in f.get("streams", {}).items():
            t = grp["time"][...]
            v = grp["value"][...]
            n = min(len(t), len(v))   # a crash between the two writes leaves one longer
            run.streams[name] = Stream(name, t[:n], v[:n], _attr(grp.attrs.get("units", "")),
                                       float(grp.attrs.get("rate", np.nan)))
        if "events" in f:
            for row in f["events"][...]:
                run.events.append(Event(float(row["time"]), row["kind"].decode(), int(row["cycle"]),
                                        row["detail"].decode("utf-8", "replace")))
        if "results" in f and "json" in f["results"].attrs:
            run.results = json.loads(_attr(f["results"].attrs["json"]))
    return run


def read_frames(path: str | Path, camera: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """The frames of ``camera`` (float grey levels), their times and the group's attributes."""
    with h5py.File(path, "r", swmr=True) as f:
        if "images" not in f or camera not in f["images"]:
            raise RunFileError(f"{path}: no frames from camera {camera!r}")
        g = f["images"][camera]
        scale = float(g["frames"].attrs.get("scale", 1.0))
        return g["frames"][...].astype(np.float64) / scale, g["time"][...], {k: _attr(v) for k, v in g.attrs.items()}
