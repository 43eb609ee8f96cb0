"""The run file: one HDF5 file per run, written in SWMR mode (docs/run-file.md). Streams are
buffered in memory and flushed at least every ``flush_interval`` seconds, all of them to one flush
point (a run-clock time), so a killed process leaves a file whose streams end together. After
every flush one row of ``flush_points`` records each stream's length: a reader of a crashed file
cuts the streams there, even when the kill came in the middle of a flush. The final status and
the results are written after the SWMR session closes.
"""
from __future__ import annotations

import datetime as _dt
import json
import logging
import math
import os
import threading
import time
from pathlib import Path

import h5py
import numpy as np

from capillab import __version__, clock
from capillab.analysis.events import EventKind
from capillab.analysis.provenance import new_uid, software
from capillab.analysis.runfile import (
    SAMPLE_UNITS,
    RunFileError,
    check_file,
    consistent_length,
    flushed_counts,
    swmr_copy,
)

from . import h5
from .disk import SAMPLE_BYTES, DiskFull, Reserve, is_enospc, room_for

log = logging.getLogger("capillab")

FORMAT_VERSION = "1.2"
IMAGE_SCALE = 256.0
FILE_MODE = 0o644
EVENT_DTYPE = np.dtype([("time", "<f8"), ("kind", "S24"), ("cycle", "<i4"), ("detail", "S232"),
                        ("value", "<f8"), ("units", "S16")])


def _now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def _concat(items: list) -> np.ndarray:
    """Scalars and blocks appended to one buffer, as one float64 array."""
    if not any(isinstance(x, np.ndarray) for x in items):
        return np.asarray(items, dtype=float)
    return np.concatenate([np.atleast_1d(np.asarray(x, dtype=float)) for x in items])


def _append(ds, n: int, arr: np.ndarray) -> None:
    """Append a float64 block to a 1-D dataset holding ``n`` items: resize, then one
    hyperslab write through h5py's low-level API (the high-level ``ds[n:] = arr`` spends more
    on building its selection than on the write)."""
    m = len(arr)
    ds.resize((n + m,))
    fspace = ds.id.get_space()
    fspace.select_hyperslab((n,), (m,))
    ds.id.write(h5py.h5s.create_simple((m,)), fspace, np.ascontiguousarray(arr, dtype="<f8"))


def _frame_counts(image) -> np.ndarray:
    """A frame's grey levels as stored: x IMAGE_SCALE, rounded, within uint16; NaN as 0 and
    +-inf at the range's ends (an invalid frame is kept and faulted)."""
    a = np.array(image, dtype=np.float64)            # a copy: worked on in place below
    np.multiply(a, IMAGE_SCALE, out=a)
    np.rint(a, out=a)
    np.clip(a, 0, 65535, out=a)                      # NaN stays NaN through clip ...
    bad = np.isnan(a)
    if bad.any():
        a[bad] = 0.0                                 # ... and is stored as 0
    return a.astype("<u2")


def _append_frame(ds, n: int, frame: np.ndarray) -> None:
    """Append one frame to a (frames, height, width) dataset holding ``n``: resize, then one
    hyperslab write (the low-level API, as ``_append``)."""
    shape = ds.shape[1:]
    ds.resize((n + 1,) + shape)
    fspace = ds.id.get_space()
    fspace.select_hyperslab((n, 0, 0), (1,) + shape)
    ds.id.write(h5py.h5s.create_simple((1,) + shape), fspace, np.ascontiguousarray(frame, dtype="<u2"))


def unique_run_path(out_dir: str | Path, protocol: str) -> Path:
    """A new file name that never overwrites an existing run."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    for n in range(1, 10000):
        path = out / f"{stamp}-{protocol}-{n:03d}.h5"
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, FILE_MODE)
        except FileExistsError:
            continue
        os.close(fd)
        return path
    raise RuntimeError(f"no free run-file name in {out}")


class RunRecorder:
    #: frames are stored as grey level x IMAGE_SCALE in uint16: grey levels lie in [0, 256)
    IMAGE_LIMIT = 65536 / IMAGE_SCALE
    def __init__(self, path: str | Path, protocol: str, metadata: dict,
                 streams: dict[str, str], flush_interval: float = 0.5, compression: str | None = None,
                 images: dict[str, tuple[int, int]] | None = None):
        self.path = Path(path)
        self.protocol = protocol
        self._lock = threading.RLock()
        self._buffers: dict[str, tuple[list, list]] = {name: ([], []) for name in streams}
        self._events: list[tuple] = []
        self._last_t: dict[str, float] = {}                # newest sample time seen per stream
        self._counts: dict[str, int] = dict.fromkeys(streams, 0)  # samples written per stream
        self.flush_interval = flush_interval
        # a stream with no sample for this long no longer holds the flush point back
        self.hold = max(2.0 * flush_interval, 1.0)
        # the flush cadence is about a crash losing little work: wall seconds, whatever the run's clock
        self._last_flush = time.monotonic()
        self.t0 = clock.now()
        self.closed = False
        #: why writing stopped: the disk had no room left (daq/disk.py); None while writing
        self.disk_full: str | None = None
        self._hdf5_failed = False           # a write failed inside HDF5 (nothing more is written)
        self._reserve = Reserve(self.path)
        from .taps import Taps

        self.taps = Taps()
        os.close(os.open(self.path, os.O_CREAT | os.O_WRONLY, FILE_MODE))   # 0644, not 0755
        f = h5py.File(self.path, "w", libver="latest")
        f.attrs["format"] = "capillab-run"
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["capillab_version"] = __version__
        f.attrs["protocol"] = protocol
        f.attrs["status"] = "running"
        f.attrs["start_time"] = _now_iso()
        f.attrs["end_time"] = ""
        f.attrs["reason"] = ""
        f.attrs["clock"] = ("simulated seconds since start_time (the in-process simulated bench's clock)"
                            if clock.simulated() else "monotonic seconds since start_time")
        f.attrs["clock_origin_monotonic"] = self.t0
        f.attrs["uid"] = self.uid = new_uid()
        f.attrs["software"] = json.dumps(software())
        metadata = dict(metadata)
        if isinstance(metadata.get("sample"), dict) and "sample_units" not in metadata:
            metadata["sample_units"] = {k: SAMPLE_UNITS[k] for k in metadata["sample"]
                                        if SAMPLE_UNITS.get(k)}
        for key, value in metadata.items():
            f.attrs[key] = value if isinstance(value, str) else json.dumps(value, default=float)
        g = f.create_group("streams")   # plain HDF5 group (NXroot allows NXentry only)
        for name, unit in streams.items():
            sg = g.create_group(name)
            sg.attrs["units"] = unit
            sg.attrs["rate"] = np.nan
            # a checksum per chunk (HDF5's Fletcher-32 filter): a damaged block is a read error,
            # not data that silently changed
            kw = {"fletcher32": True} | ({"compression": compression} if compression else {})
            t = sg.create_dataset("time", shape=(0,), maxshape=(None,), dtype="<f8", chunks=(4096,), **kw)
            t.attrs["units"] = "s"
            v = sg.create_dataset("value", shape=(0,), maxshape=(None,), dtype="<f8", chunks=(4096,), **kw)
            v.attrs["units"] = unit
        ev = f.create_dataset("events", shape=(0,), maxshape=(None,), dtype=EVENT_DTYPE, chunks=(256,),
                              fletcher32=True)
        ev.attrs["time_units"] = "s"
        fp = f.create_dataset("flush_points", shape=(0, 1 + len(streams)), maxshape=(None, 1 + len(streams)),
                              dtype="<f8", chunks=(256, 1 + len(streams)), fletcher32=True)
        fp.attrs["columns"] = json.dumps(["time"] + list(streams))
        fp.attrs["description"] = ("per flush: the run-clock time every stream is complete up to, "
                                   "then each stream's length")
        self.images = dict(images or {})
        _create_images(f, self.images)
        f.swmr_mode = True
        self._file = f
        # dataset handles kept open: a lookup by name costs more than the write (h5py)
        self._ds = {name: (h5.dataset(f, f"streams/{name}/time"), h5.dataset(f, f"streams/{name}/value"))
                    for name in streams}
        self._frame_ds = {cam: (h5.dataset(f, f"images/{cam}/frames"), h5.dataset(f, f"images/{cam}/time"))
                          for cam in self.images}
        # None once closed
        self._events_ds: h5py.Dataset | None = h5.dataset(f, "events")
        self._flush_points: h5py.Dataset | None = h5.dataset(f, "flush_points")

    # --- writing ------------------------------------------------------------------------
    def clock(self) -> float:
        return clock.now() - self.t0

    def _check_room(self, nbytes: int) -> None:
        """Stop writing, before HDF5 meets a full disk (daq/disk.py), with DiskFull."""
        if self.disk_full:
            raise DiskFull(self.disk_full)
        try:
            room_for(self.path, nbytes)
        except DiskFull as exc:
            self.disk_full = str(exc)
            self._reserve.release()          # the room to close the file
            raise

    def _write_failed(self, exc: BaseException) -> None:
        """A write that found the disk full anyway (another program filled it): DiskFull."""
        if not is_enospc(exc):
            raise exc
        self._hdf5_failed = True
        self._reserve.release()
        self.disk_full = f"run file {self.path}: disk full while writing: {exc}"[:300]
        raise DiskFull(self.disk_full) from None

    def record(self, stream: str, t: float, value: float) -> None:
        if self.disk_full:
            raise DiskFull(self.disk_full)
        with self._lock:
            ts, vs = self._buffers[stream]
            ts.append(t)
            vs.append(value)
            self._last_t[stream] = t
        self.taps.feed(stream, (t,), (value,))
        self.maybe_flush()

    def record_block(self, stream: str, times, values) -> None:
        """A block of samples (numpy arrays are kept as arrays: no per-sample Python work)."""
        times = np.asarray(times, dtype=float)
        values = np.asarray(values, dtype=float)
        with self._lock:
            ts, vs = self._buffers[stream]
            ts.append(times)
            vs.append(values)
            if len(times):
                self._last_t[stream] = float(times[-1])
        self.taps.feed(stream, times, values)
        self.maybe_flush()

    def record_frame(self, camera: str, t: float, image: np.ndarray) -> None:
        """One camera frame, written at once (frames are large; they are not buffered), made
        durable with the streams at the flush cadence."""
        with self._lock:
            self._check_room(2 * int(np.asarray(image).size) + (64 << 10))
            try:
                self._write_frame(camera, t, image)
            except (OSError, RuntimeError) as exc:
                self._write_failed(exc)
        self.taps.feed_frame(camera, t, image)
        self.maybe_flush()

    def _write_frame(self, camera: str, t: float, image) -> None:
        fr, tt = self._frame_ds[camera]
        n = tt.shape[0]
        _append_frame(fr, n, _frame_counts(image))
        _append(tt, n, np.array([t], dtype="<f8"))   # made durable by the next flush (its f.flush())

    def event(self, kind: EventKind | str, t: float | None = None, cycle: int = -1, detail: str = "",
              value: float = math.nan, units: str = "") -> None:
        """One event; numbers travel in ``value`` with their ``units`` (NaN and "" when none),
        never inside ``detail`` (docs/run-file.md, format 1.1)."""
        kind_b = _event_kind(kind)
        value = float(value)
        units_b = str(units).encode("utf-8")
        if len(units_b) > EVENT_DTYPE["units"].itemsize:
            raise ValueError(f"event units {units!r} longer than {EVENT_DTYPE['units'].itemsize} bytes")
        with self._lock:
            row = (self.clock() if t is None else float(t), kind_b, int(cycle),
                   str(detail).encode("utf-8", "replace")[:232], value, units_b)
            self._events.append(row)
        self.taps.feed_event(row)
        self.flush()

    def maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush_point(self) -> float:
        """The run-clock time every stream can be written up to: the oldest of the newest
        samples of the streams still being fed (so samples taken together are written together).
        A stream silent for ``hold`` seconds no longer counts; one that has not delivered yet holds
        everything back for the first ``hold`` seconds of the run."""
        now = self.clock()
        if now < self.hold and len(self._last_t) < len(self._buffers):
            return -math.inf
        live = [t for t in self._last_t.values() if t >= now - self.hold]
        return min(live) if live else math.inf

    def flush(self, final: bool = False) -> None:
        """Write every buffered sample up to the flush point (all of them when ``final``), the
        pending events, then one ``flush_points`` row; a crash leaves consistent streams."""
        with self._lock:
            if self.closed or self.disk_full:
                return        # nothing more is written to a full disk (close still closes)
            pending = sum(len(x) if isinstance(x, np.ndarray) else 1
                          for ts, _ in self._buffers.values() for x in ts)
            self._check_room(pending * SAMPLE_BYTES + len(self._events) * EVENT_DTYPE.itemsize + (64 << 10))
            try:
                self._write(final)
            except (OSError, RuntimeError) as exc:
                self._write_failed(exc)

    def _write(self, final: bool) -> None:
        f, events, fp = self._file, self._events_ds, self._flush_points
        if events is None or fp is None:
            return                  # closed (flush() checks first; this says so to the checker)
        cut = math.inf if final else self.flush_point()
        for name, (ts, vs) in self._buffers.items():
            if not ts:
                continue
            t, v = _concat(ts), _concat(vs)
            ts.clear()
            vs.clear()
            if cut < math.inf:
                keep = t <= cut
                if not keep.all():
                    later_t, later_v = t[~keep], v[~keep]
                    if len(later_t) <= 64:      # scalars keep _concat on its fast path
                        ts.extend(later_t.tolist())
                        vs.extend(later_v.tolist())
                    else:
                        ts.append(later_t)
                        vs.append(later_v)
                    t, v = t[keep], v[keep]
            if not len(t):
                continue
            n = self._counts[name]            # both datasets of a stream hold n samples
            for ds, arr in zip(self._ds[name], (t, v)):
                _append(ds, n, arr)
                ds.flush()
            self._counts[name] += len(t)
        if self._events:
            ds = events
            n = ds.shape[0]
            ds.resize((n + len(self._events),))
            ds[n:] = np.array(self._events, dtype=EVENT_DTYPE)
            ds.flush()
            self._events.clear()
        n = fp.shape[0]
        fp.resize((n + 1, fp.shape[1]))
        point = cut if cut < math.inf else max(self._last_t.values(), default=self.clock())
        fp[n] = [point] + [float(self._counts[k]) for k in self._buffers]
        f.flush()                 # after the streams' own flushes: flush_points goes last
        self._last_flush = time.monotonic()

    def close(self, status: str, reason: str = "", results: dict | None = None,
              end_metadata: dict | None = None) -> None:
        """Flush, leave SWMR, then write the final status, end metadata and results.

        After a full disk (``disk_full``) the samples not yet written are dropped, the events
        (the fault, the stops) and the status are written in the room kept for it; when HDF5
        itself met the full disk nothing more is written and the file is left ``running`` for
        ``capillab recover`` (DiskFull says so)."""
        with self._lock:
            if self.closed:
                return
            self._reserve.release()
            broken = self.disk_full is not None and self._hdf5_failed
            if self.disk_full is not None and not broken:
                for ts, vs in self._buffers.values():
                    ts.clear()
                    vs.clear()
                self._write_quietly()
            elif not broken:
                self.flush(final=True)
            self._ds, self._events_ds, self._flush_points = {}, None, None
            try:
                self._file.close()
            except (OSError, RuntimeError) as exc:
                if self.disk_full is None:
                    raise
                log.warning("run file %s: not closed cleanly: %s", self.path, exc)
            finally:
                self.closed = True
        if broken:
            raise DiskFull(f"{self.disk_full}; the file is left running: 'capillab recover {self.path}' "
                           "closes it")
        try:
            self._finish(status, reason, results, end_metadata)
        except (OSError, RuntimeError) as exc:
            if not is_enospc(exc):
                raise
            raise DiskFull(f"run file {self.path}: disk full while closing it: the file is left running: "
                           f"'capillab recover {self.path}' closes it") from None

    def _write_quietly(self) -> None:
        """The last events of a run stopped by a full disk, within the room kept for them."""
        try:
            self._write(final=True)
        except (OSError, RuntimeError) as exc:
            self._hdf5_failed = True
            log.warning("run file %s: the last events not written: %s", self.path, exc)

    def _finish(self, status, reason, results, end_metadata) -> None:
        with h5py.File(self.path, "r+") as f:
            f.attrs["status"] = str(status)      # h5py refuses a str subclass such as RunStatus
            f.attrs["reason"] = reason
            f.attrs["end_time"] = _now_iso()
            f.attrs["duration"] = self.clock()
            for key, value in (end_metadata or {}).items():
                f.attrs[key] = value if isinstance(value, str) else json.dumps(value, default=float)
            for name in h5.names(h5.group(f, "streams")):
                grp = h5.group(f, f"streams/{name}")
                t = h5.dataset(grp, "time")
                if t.shape[0] > 1:
                    dt = np.diff(t[...])
                    if np.all(dt > 0) and np.std(dt) < 0.01 * np.mean(dt):
                        grp.attrs["rate"] = 1.0 / float(np.mean(dt))
            if results is not None:
                write_results(f, results)
            from .nexus import write_default_plot

            write_default_plot(f, self.protocol, results)


def _event_kind(kind: EventKind | str) -> bytes:
    """An event kind as stored: an EventKind or a str, ASCII, 1-24 bytes (never cut short)."""
    text = kind.value if isinstance(kind, EventKind) else kind
    if not isinstance(text, str) or not text:
        raise ValueError(f"event kind must be an EventKind or a non-empty str, not {kind!r}")
    try:
        b = text.encode("ascii")
    except UnicodeEncodeError:
        raise ValueError(f"event kind {text!r} is not ASCII") from None
    if len(b) > EVENT_DTYPE["kind"].itemsize:
        raise ValueError(f"event kind {text!r} longer than {EVENT_DTYPE['kind'].itemsize} bytes")
    return b


def _create_images(f: h5py.File, images: dict[str, tuple[int, int]]) -> None:
    """``images/<camera>``: growing uint16 frames (grey level x IMAGE_SCALE) and their times,
    for each camera and its (height, width); no group without a camera."""
    if not images:
        return
    ig = f.create_group("images")
    for name, (h, w) in images.items():
        cg = ig.create_group(name)
        fr = cg.create_dataset("frames", shape=(0, h, w), maxshape=(None, h, w), dtype="<u2",
                               chunks=(1, h, w), fletcher32=True)
        fr.attrs["scale"] = IMAGE_SCALE
        fr.attrs["description"] = "grey level x scale, rounded (uint16)"
        t = cg.create_dataset("time", shape=(0,), maxshape=(None,), dtype="<f8", chunks=(256,),
                              fletcher32=True)
        t.attrs["units"] = "s"
        cg.attrs["pixel_size"] = np.nan


def write_results(f: h5py.File, results: dict) -> None:
    """``results/``: every key as an attribute (JSON for lists), arrays as datasets, a nested
    result (granular-evaporation's ``evaporation``) as a subgroup the same way, and the whole
    object as JSON text in ``results.attrs['json']``."""
    if "results" in f:
        del f["results"]
    g = f.create_group("results")       # plain HDF5 group; /entry/results links to it (NeXus)
    g.attrs["json"] = json.dumps(results, default=float)
    units = results.get("units")
    _write_result_items(g, results, units if isinstance(units, dict) else {})


def _write_result_items(g: h5py.Group, results: dict, units: dict) -> None:
    """Each result of ``results`` into ``g`` (numbers and numeric lists as datasets with their
    units, a nested result's by its own name); a nested dict of results as a subgroup."""
    for key, value in results.items():
        numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
        if numeric or (isinstance(value, (list, tuple)) and value and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
            d = g.create_dataset(key, data=np.asarray(value, dtype=float))
            d.attrs["units"] = str(units.get(key, ""))
            if numeric:
                g.attrs[key] = value          # format 1.0 readers found scalars here
        elif isinstance(value, (str, bool)):
            g.attrs[key] = value
        elif isinstance(value, dict) and key != "units" and value and "/" not in key:
            _write_result_items(g.create_group(key), value, units)
        else:
            g.attrs[key] = json.dumps(value, default=float)


def recover(path: str | Path, out: str | Path | None = None, timeout: float | None = None) -> Path:
    """A clean copy of a run file whose writer died (HDF5 keeps its open-for-write flag set, so
    only a SWMR reader opens it), ``<name>-recovered.h5`` by default. The copy is read through a
    SWMR reader in a child process with a deadline (analysis.runfile.swmr_copy); its streams are
    cut to the last full flush, status ``running`` becomes ``crashed`` and the reason notes the
    recovery. A file that opens plainly is copied the same way (its status is kept unless it says
    ``running``). Raises RunFileError for a file that is not a readable run file and
    FileExistsError when the output exists."""
    src = Path(path)
    dst = Path(out) if out else src.with_name(src.stem + "-recovered.h5")
    check_file(src)
    Reserve.path_for(src).unlink(missing_ok=True)   # a dead writer's reserve: room for the copy
    fd = os.open(dst, os.O_CREAT | os.O_EXCL | os.O_WRONLY, FILE_MODE)
    os.close(fd)
    try:
        swmr_copy(src, dst, timeout)
        with h5py.File(dst, "r+") as g:
            if _attr_str(g.attrs.get("format")) != "capillab-run":
                raise RunFileError(f"{src}: not a capillab run file (no format='capillab-run' attribute)")
            _cut_to_last_flush(g)
            status = _attr_str(g.attrs.get("status", ""))
            if status in ("running", ""):
                g.attrs["status"] = "crashed"
            note = f"recovered from {src.name} on {_now_iso()}"
            old = _attr_str(g.attrs.get("reason", ""))
            g.attrs["reason"] = f"{old}; {note}" if old else note
            g.attrs["recovered_from"] = src.name
    except BaseException:
        dst.unlink(missing_ok=True)
        raise
    return dst


def _attr_str(v) -> str:
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v if v is not None else "")


def _cut_to_last_flush(g: h5py.File) -> None:
    """Streams of a recovered copy: time and value of equal length, none beyond the last full
    flush (format 1.1 ``flush_points``)."""
    flushed = flushed_counts(g)
    for name in h5.names(h5.group(g, "streams") if "streams" in g else None):
        t, v = h5.dataset(g, f"streams/{name}/time"), h5.dataset(g, f"streams/{name}/value")
        n = consistent_length(t.shape[0], v.shape[0], None if flushed is None else flushed.get(name))
        for ds in (t, v):
            if ds.shape[0] != n:
                ds.resize((n,))
