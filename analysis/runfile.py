"""Reading run files (docs/run-file.md) without the recorder, in bounded time.

How a file opens (docs/run-file.md, "Opening a run file"):

1. checks before HDF5 sees the file: it exists, is not empty, carries the HDF5 signature;
2. a plain ``h5py.File(path, "r")``: every closed file (completed, aborted, failed, recovered)
   opens so, with HDF5's own end-of-file check (a truncated file is an error at once);
3. a file whose writer is still running or died (HDF5's "already open for write" flag) is read
   through SWMR, but never in this process: a SWMR reader skips the end-of-file check and retries
   damaged metadata without end, inside the C library (Ctrl-C does not reach it). A child process
   copies the file within a deadline into a temporary clean file; past the deadline it is killed
   and the file is reported damaged.

A truncated, empty or foreign file is a :class:`RunFileError` with a one-line message.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import select
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
SWMR_TIMEOUT = 3.0          # s: the deadline of a SWMR copy, plus the file size over COPY_RATE
#: s a SWMR reader may take to start (Python and h5py imported) before its deadline begins:
#: starting is not what hangs on damaged metadata, and on a busy computer it takes seconds
START_LIMIT = 60.0
COPY_RATE = 100e6           # B/s assumed for the SWMR copy when setting its deadline
TRUNCATION_RETRY = 0.2      # s: a live writer's file can look truncated for an instant
UNFINISHED = ("running", "crashed")

#: units of the ``[sample]`` keys (daq/sample.py, SI, angles in degrees), for files written before
#: format 1.2 (which carry them in the root attribute ``sample_units``)
SAMPLE_UNITS = {
    "gripper_radius": "m", "gripper_semi_axis_radial": "m", "gripper_semi_axis_axial": "m",
    "contact_separation": "m", "volume": "m^3", "surface_tension": "N/m",
    "theta_gripper_deg": "degree", "theta_component_deg": "degree",
    "theta_gripper_receding_deg": "degree", "theta_component_receding_deg": "degree",
    "theta_gripper_advancing_deg": "degree", "theta_component_advancing_deg": "degree",
    "pad_radius": "m", "gap": "m", "shuttle_mass": "kg", "shuttle_stiffness": "N/m",
    "sphere_radius": "m", "sphere_density": "kg/m^3", "sphere_sound_speed": "m/s",
    "wire_diameter": "m", "wire_density": "kg/m^3", "wire_length": "m", "frequency": "Hz",
    "reflector_distance": "m", "air_density": "kg/m^3", "sound_speed": "m/s", "tube_radius": "m",
    "temperature": "K", "mode": "",
}


class RunFileError(Exception):
    """The file is missing, empty, truncated, damaged, not HDF5 or not a capillab run file."""


class NoFrames(RunFileError):
    """The run holds no frames of that camera (it had none): an analysis goes on without them.
    A file whose frames cannot be read is a RunFileError, not this."""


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
    value: float = math.nan      # format 1.1; NaN when the event carries no number
    units: str = ""


@dataclass
class Run:
    path: Path
    attrs: dict
    streams: dict[str, Stream] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    results: dict | None = None
    opened: str = "plain"        # "plain", or "swmr" for a file whose writer never closed it
    flushed: dict | None = None  # unfinished files: samples per stream at the last full flush

    @property
    def status(self) -> str:
        return self.attrs.get("status", "unknown")

    @property
    def protocol(self) -> str:
        return self.attrs.get("protocol", "")

    @property
    def uid(self) -> str:
        """The run's unique id (format 1.2 root attribute ``uid``); for older files a stable
        name-based one (analysis.provenance.legacy_uid)."""
        uid = self.attrs.get("uid")
        if uid:
            return str(uid)
        from .provenance import legacy_uid

        return legacy_uid(self.attrs)

    def sample_units(self) -> dict:
        """Units of the numeric ``[sample]`` values (``sample_units``, else SAMPLE_UNITS)."""
        stored = self.meta("sample_units")
        if isinstance(stored, dict):
            return {str(k): str(v) for k, v in stored.items()}
        sample = self.meta("sample", {}) or {}
        return {k: SAMPLE_UNITS[k] for k in sample if SAMPLE_UNITS.get(k)}

    def settings_units(self) -> dict:
        """Units of the protocol settings (``settings_units``, format 1.2; {} before)."""
        stored = self.meta("settings_units")
        return {str(k): str(v) for k, v in stored.items()} if isinstance(stored, dict) else {}

    @property
    def unfinished(self) -> bool:
        """The writer never closed the file: still running, or crashed (``recover``)."""
        return self.status in UNFINISHED or self.opened == "swmr"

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
        return [e for e in self.events if e.kind == str(kind)]

    def to_xarray(self, resample: str | None = None, rate: float | None = None):
        """The streams as an xarray.Dataset (analysis.tables.to_xarray)."""
        from .tables import to_xarray

        return to_xarray(self, resample, rate)

    def to_dataframe(self, resample: str | None = None, rate: float | None = None):
        """The streams as a pandas.DataFrame (analysis.tables.to_dataframe)."""
        from .tables import to_dataframe

        return to_dataframe(self, resample, rate)


def _attr(v):
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.generic):
        return v.item()
    return v


# --- checks before HDF5 ----------------------------------------------------------------------
def superblock(path: str | Path) -> dict:
    """Where the HDF5 signature is (0, 512, 1024, ... bytes: after a user block), the superblock
    version, its file-consistency flags (bit 0: open for write, bit 2: SWMR writer) and the end of
    file it records (HDF5 File Format Specification 3.0, section II.A "Superblock", versions 0-3).
    Empty when the file has no signature."""
    p = Path(path)
    size = p.stat().st_size
    with open(p, "rb") as fh:
        offset = 0
        while offset + 8 <= size:
            fh.seek(offset)
            head = fh.read(64)
            if head[:8] == HDF5_SIGNATURE:
                break
            offset = 512 if offset == 0 else offset * 2
        else:
            return {}
    out = {"offset": offset, "version": head[8] if len(head) > 8 else -1, "size": size}
    try:
        if out["version"] in (2, 3):
            o = head[9]
            out["flags"] = head[11]
            fmt = {4: "<I", 8: "<Q"}[o]
            out["eof"] = offset + struct.unpack_from(fmt, head, 12 + 2 * o)[0]
        elif out["version"] in (0, 1):
            o = head[13]
            out["flags"] = struct.unpack_from("<I", head, 20)[0]
            base = 24 if out["version"] == 0 else 28
            fmt = {4: "<I", 8: "<Q"}[o]
            out["eof"] = offset + struct.unpack_from(fmt, head, base + 2 * o)[0]
    except (KeyError, struct.error, IndexError):
        pass
    return out


def check_file(path: str | Path) -> dict:
    """The checks before HDF5 opens anything; returns the superblock summary."""
    p = Path(path)
    if not p.exists():
        raise RunFileError(f"{p}: no such file")
    if not p.is_file():
        raise RunFileError(f"{p}: not a file")
    try:
        sb = superblock(p)
        size = p.stat().st_size
    except OSError as exc:
        raise RunFileError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if size == 0:
        raise RunFileError(f"{p}: empty file (0 bytes)")
    if not sb:
        raise RunFileError(f"{p}: not an HDF5 file (no HDF5 signature)")
    return sb


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _open_plain(p: Path, sb: dict):
    """The file opened plainly, or None when its writer flag is set (a live or crashed writer)."""
    deadline = time.monotonic() + TRUNCATION_RETRY
    while True:
        try:
            return h5py.File(p, "r")
        except OSError as exc:
            msg = str(exc)
            if "already open for write" in msg or "consistency flags" in msg:
                return None
            if "truncated" in msg:
                # a SWMR writer updates the superblock's end of file before it extends the file:
                # for an instant a live file looks truncated (seen about once in 10^4 opens)
                if sb.get("flags", 0) & 0x5 and time.monotonic() < deadline:
                    time.sleep(0.05)
                    continue
                eof = sb.get("eof")
                said = f"; its superblock says {eof}" if eof else ""
                raise RunFileError(f"{p}: truncated file ({p.stat().st_size} bytes{said})") from None
            raise RunFileError(f"{p}: not a readable HDF5 file ({_one_line(msg)})") from None


# --- the SWMR copy in a child process ----------------------------------------------------------
_CHILD = r"""
import sys
import h5py
print("ready", flush=True)
src, dst, what = sys.argv[1], sys.argv[2], sys.argv[3]
try:
    with h5py.File(src, "r", swmr=True) as f, h5py.File(dst, "w") as g:
        for key, value in f.attrs.items():
            g.attrs[key] = value
        if what == "all":
            for name in f:
                f.copy(f[name], g, name=name)
except Exception as exc:
    print(" ".join(f"{type(exc).__name__}: {exc}".split()), file=sys.stderr)
    sys.exit(3)
"""


def swmr_copy(src: str | Path, dst: str | Path, timeout: float | None = None,
              attrs_only: bool = False) -> None:
    """Copy ``src`` (a file whose writer never closed it) to ``dst`` through a SWMR reader in a
    child process, killed at the deadline (default SWMR_TIMEOUT + size / COPY_RATE), counted
    from the moment the reader is ready to read (it says so on its stdout)."""
    src, dst = Path(src), Path(dst)
    if timeout is None:
        timeout = SWMR_TIMEOUT + src.stat().st_size / COPY_RATE
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(src), str(dst),
                             "attrs" if attrs_only else "all"],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        _started(proc, src)
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise RunFileError(f"{src}: damaged file (no SWMR read within {timeout:.1f} s: truncated "
                           "or overwritten metadata)") from None
    except BaseException:            # Ctrl-C: the child goes with us
        proc.kill()
        proc.communicate()
        raise
    if proc.returncode != 0:
        why = _one_line(err) or f"exit {proc.returncode}"
        raise RunFileError(f"{src}: not readable as a live or crashed HDF5 file ({why})")


def _started(proc: subprocess.Popen, src: Path) -> None:
    """Wait until the SWMR reader has started (``ready``, or its end when it failed to start:
    its exit status and stderr then say why), at most START_LIMIT."""
    ready, _, _ = select.select([proc.stdout], [], [], START_LIMIT)
    if not ready:
        proc.kill()
        proc.communicate()
        raise RunFileError(f"{src}: the SWMR reader did not start within {START_LIMIT:g} s")
    proc.stdout.readline()


@contextlib.contextmanager
def open_run_file(path: str | Path, timeout: float | None = None, attrs_only: bool = False):
    """``(h5py.File, how)`` for reading, ``how`` being "plain" or "swmr" (read from a clean
    temporary copy made by :func:`swmr_copy`). Never hangs; RunFileError for a bad file."""
    p = Path(path)
    sb = check_file(p)
    f = _open_plain(p, sb)
    if f is not None:
        with f:
            yield f, "plain"
        return
    fd, tmp = tempfile.mkstemp(prefix="capillab-swmr-", suffix=".h5")
    os.close(fd)
    try:
        swmr_copy(p, tmp, timeout, attrs_only=attrs_only)
        try:
            g = h5py.File(tmp, "r")
        except OSError as exc:
            raise RunFileError(f"{p}: damaged file ({_one_line(exc)})") from None
        with g:
            yield g, "swmr"
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


# --- reading -----------------------------------------------------------------------------------
def flushed_counts(f: h5py.File) -> dict | None:
    """Samples per stream at the last completed flush (format 1.1 ``flush_points``), or None
    for files without them (format 1.0)."""
    if "flush_points" not in f:
        return None
    ds = f["flush_points"]
    columns = json.loads(_attr(ds.attrs.get("columns", "[]")))
    names = columns[1:]
    if ds.shape[0] == 0:
        return dict.fromkeys(names, 0)
    last = ds[ds.shape[0] - 1]
    return {name: int(last[i + 1]) for i, name in enumerate(names)}


def consistent_length(n_time: int, n_value: int, flushed: int | None) -> int:
    """A stream's usable length: time and value alike, and no further than the last full flush
    (a crash between two dataset writes leaves one longer)."""
    n = min(n_time, n_value)
    return n if flushed is None else min(n, flushed)


def _events(ds) -> list[Event]:
    rows = ds[...]
    names = rows.dtype.names or ()
    out = []
    for row in rows:
        value = float(row["value"]) if "value" in names else math.nan
        units = row["units"].decode("utf-8", "replace") if "units" in names else ""
        out.append(Event(float(row["time"]), row["kind"].decode("ascii", "replace"), int(row["cycle"]),
                         row["detail"].decode("utf-8", "replace"), value, units))
    return out


def _read(f: h5py.File, p: Path, how: str, attrs_only: bool) -> Run:
    attrs = {k: _attr(v) for k, v in f.attrs.items()}
    if attrs.get("format") != "capillab-run":
        raise RunFileError(f"{p}: not a capillab run file (no format='capillab-run' attribute)")
    run = Run(p, attrs, opened=how)
    if attrs_only:
        return run
    flushed = flushed_counts(f) if run.unfinished else None
    run.flushed = flushed
    try:
        for name, grp in f.get("streams", {}).items():
            t, v = grp["time"], grp["value"]
            n = consistent_length(t.shape[0], v.shape[0], None if flushed is None else flushed.get(name))
            run.streams[name] = Stream(name, t[:n], v[:n], _attr(grp.attrs.get("units", "")),
                                       float(grp.attrs.get("rate", np.nan)))
        if "events" in f:
            run.events = _events(f["events"])
        if "results" in f and "json" in f["results"].attrs:
            run.results = json.loads(_attr(f["results"].attrs["json"]))
    except (KeyError, OSError, ValueError, TypeError) as exc:
        raise RunFileError(f"{p}: damaged run file ({_one_line(exc)})") from None
    return run


def read_run(path: str | Path, timeout: float | None = None, attrs_only: bool = False) -> Run:
    """The run in ``path``; ``attrs_only`` reads the root attributes alone (quick listings).
    Unfinished files (status ``running``/``crashed``) are cut to their last full flush."""
    p = Path(path)
    with open_run_file(p, timeout, attrs_only=attrs_only) as (f, how):
        return _read(f, p, how, attrs_only)


def read_frames(path: str | Path, camera: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """The frames of ``camera`` (float grey levels), their times and the group's attributes."""
    with open_run_file(path) as (f, _how):
        if "images" not in f or camera not in f["images"]:
            raise NoFrames(f"{path}: no frames from camera {camera!r}")
        g = f["images"][camera]
        scale = float(g["frames"].attrs.get("scale", 1.0))
        n = min(g["frames"].shape[0], g["time"].shape[0])
        try:
            return (g["frames"][:n].astype(np.float64) / scale, g["time"][:n],
                    {k: _attr(v) for k, v in g.attrs.items()})
        except OSError as exc:        # a chunk whose checksum fails, a truncated block
            raise RunFileError(f"{path}: damaged frames of camera {camera!r} ({_one_line(exc)})") from None
