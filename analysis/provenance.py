"""Who made a run file or an analysis version: capillab's version, the git commit of the
checkout it runs from (when it is installed from one), Python and the versions of the packages
the results depend on. Also the run's unique id. Stored as JSON (``software``) in the run file
and in every analysis version (docs/run-file.md, format 1.2)."""
from __future__ import annotations

import functools
import importlib.metadata
import platform
import subprocess
import uuid
from pathlib import Path

from capillab import __version__

#: distribution name -> the key it is shown under
PACKAGES = {"numpy": "numpy", "scipy": "scipy", "h5py": "h5py",
            "opencv-python-headless": "opencv", "opencv-python": "opencv", "pint": "pint",
            "pandas": "pandas", "xarray": "xarray"}


def new_uid() -> str:
    """A run's unique id: a random UUID (RFC 4122 version 4), canonical text."""
    return str(uuid.uuid4())


def legacy_uid(attrs: dict) -> str:
    """A stable id for a file written before format 1.2 (no ``uid``): a name-based UUID
    (version 5) of its protocol, start time and clock origin, so every copy of one old file
    gets the same id, and two runs do not."""
    key = "|".join(str(attrs.get(k, "")) for k in ("protocol", "start_time", "clock_origin_monotonic"))
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"capillab-run:{key}"))


def _git(where: Path, *args: str) -> str | None:
    try:
        p = subprocess.run(["git", "-C", str(where), *args], capture_output=True, text=True,
                           timeout=5, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError):
        return None
    return p.stdout.strip() if p.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def git_identity() -> dict:
    """{"commit", "dirty"} of the checkout capillab is installed from (pip install -e), or {}
    when it is not in a git work tree (a wheel install) or git is missing."""
    here = Path(__file__).resolve().parent
    top = _git(here, "rev-parse", "--show-toplevel")
    if not top or not (Path(top) / "pyproject.toml").is_file():
        return {}
    commit = _git(here, "rev-parse", "HEAD")
    if not commit:
        return {}
    status = _git(here, "status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": bool(status)}


@functools.lru_cache(maxsize=1)
def package_versions() -> dict:
    out = {}
    for dist, key in PACKAGES.items():
        if key in out:
            continue
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


def software() -> dict:
    """The code identity stored with a run and with every analysis version."""
    out = {"capillab": __version__, "python": platform.python_version()}
    git = git_identity()
    if git:
        out["git_commit"] = git["commit"]
        out["git_dirty"] = git["dirty"]
    out["packages"] = package_versions()
    return out
