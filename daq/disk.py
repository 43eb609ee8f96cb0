"""The disk under the run files: checked before anything opens, watched while a run writes.

Before a run (``check_out``): ``--out`` must be a folder (or one that can be made), writable
(a probe file is created and removed, since permission bits say nothing of a read-only
mount), and its filesystem must have at least ``MARGIN`` times the run's estimated file size
free (``estimate_run_bytes``). Each is a ConfigError: exit 2, one line, before any instrument
opens.

While a run writes (``room_for``): before every flush the recorder asks whether the bytes it
is about to write leave ``HEADROOM`` free. HDF5 does not survive a write that fails with
ENOSPC: its metadata cache is left half written, later calls fail and the process can end in a
segmentation fault when the file's objects are released. So the recorder stops writing while
there is still room to close the file, and raises DiskFull (a RunFailed): the run stops every
motion and output like any fault, keeps what was flushed, and closes the file ``failed``.
"""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from pathlib import Path

from .errors import ConfigError, RunFailed

#: free space kept when a run's writes stop: enough to write the final events, the status and
#: the end metadata, and for HDF5 to close the file
HEADROOM = 1 << 20
#: ``--out`` needs this many times the run's estimated size free before the run starts
MARGIN = 2.0
#: what an estimate adds for the file's own structure (groups, attributes, the bench text)
OVERHEAD = 256 << 10
#: an unplanned run (no ``plan``) is estimated at this long, s
UNPLANNED = 600.0
#: samples a second per stream when the settings give no period or rate: the links' pace
#: (about 1.7 ms per LK-G reading at 115200 baud)
DEFAULT_RATE = 600.0
#: frames estimated per camera when the protocol gives no count of its own
DEFAULT_FRAMES = 10
#: bytes per stream sample: a float64 time and a float64 value
SAMPLE_BYTES = 16


class DiskFull(RunFailed):
    """The run file's disk has no room left for the run: writes stopped before it filled."""


def is_enospc(exc: BaseException) -> bool:
    """An OSError or an h5py RuntimeError from a write that found the disk full."""
    return (isinstance(exc, OSError) and exc.errno == errno.ENOSPC) or "No space left" in str(exc)


def free_bytes(path: str | Path) -> int:
    """Free bytes of the filesystem holding ``path`` (or its nearest existing parent)."""
    return shutil.disk_usage(_existing(Path(path))).free


def room_for(path: str | Path, nbytes: int) -> None:
    """DiskFull unless writing ``nbytes`` to ``path`` leaves ``HEADROOM`` free."""
    free = free_bytes(path)
    if free - nbytes < HEADROOM:
        raise DiskFull(f"run file {path}: disk full: {free / 1e3:.0f} kB free, {nbytes / 1e3:.0f} kB to "
                       f"write and {HEADROOM / 1e3:.0f} kB kept to close the file; writing stopped "
                       "(what was flushed is kept)")


def _existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


class Reserve:
    """``HEADROOM`` bytes held in a hidden file beside the run file while it is written, given
    back when the disk is found full: the room to close the file even when another program
    took every free byte."""

    @staticmethod
    def path_for(run_file: Path) -> Path:
        return run_file.with_name(f".{run_file.name}.reserve")

    def __init__(self, run_file: Path):
        self.path = self.path_for(run_file)
        try:
            with open(self.path, "wb") as fh:
                fh.write(bytes(HEADROOM))
                fh.flush()
                os.fsync(fh.fileno())
        except OSError:
            self.release()       # no room even for the reserve: room_for stops the run at once

    def release(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)


def check_folder(out_dir: str | Path, holds: str = "run files") -> Path:
    """``--out``: a folder (or one that can be made) where a file can be written; else a
    ConfigError naming it (exit 2). Returns the nearest folder that exists."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is an existing file, not a folder for {holds}")
    base = _existing(out)
    if not base.is_dir():
        raise ConfigError(f"--out {out}: {base} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=base, prefix=".capillab-probe-"):
            pass
    except OSError as exc:
        raise ConfigError(f"--out {out}: not writable ({exc.strerror or exc})") from None
    return base


def check_out(out_dir: str | Path, estimate: int, margin: float = MARGIN) -> None:
    """``--out``: a folder (or makeable), writable, with ``margin`` x ``estimate`` bytes free;
    else a ConfigError naming it (exit 2)."""
    out = Path(out_dir)
    base = check_folder(out)
    free = shutil.disk_usage(base).free
    need = int(margin * estimate) + HEADROOM
    if free < need and not estimate:     # checked before the plan (and its size) is known
        raise ConfigError(f"--out {out}: {free / 1e6:.3g} MB free, less than the {need / 1e6:.3g} MB "
                          "any run file needs to open and close")
    if free < need:
        raise ConfigError(f"--out {out}: {free / 1e6:.3g} MB free, the run needs about "
                          f"{estimate / 1e6:.3g} MB (x{margin:g} margin + {HEADROOM >> 20} MB to close: "
                          f"{need / 1e6:.3g} MB)")


def estimate_run_bytes(protocol, settings: dict, bench_raw: dict) -> int:
    """The run file's size, roughly: every stream sampled at the settings' period (or rate)
    for the planned time, the camera frames, the file's own structure."""
    plan = protocol.plan()
    seconds = float(sum(plan)) if plan else UNPLANNED
    period = settings.get("sample_period")
    rate = settings.get("rate")
    if isinstance(period, float) and period > 0:
        per_second = 1.0 / period
    elif isinstance(rate, float) and rate > 0:
        per_second = rate
    else:
        per_second = DEFAULT_RATE
    streams = len(protocol.streams())
    total = OVERHEAD + seconds * per_second * streams * SAMPLE_BYTES
    images = protocol.images(bench_raw) or {}
    frames = protocol.planned_frames()
    for h, w in images.values():
        total += (DEFAULT_FRAMES if frames is None else frames) * h * w * 2
    return int(total)

