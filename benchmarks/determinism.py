"""Does one seed give one run? Every protocol on its in-process simulated bench, twice.

    python benchmarks/determinism.py                  # every protocol, seed 1, the seeds table's short runs
    python benchmarks/determinism.py -p acoustic-wire --seed 3
    python benchmarks/determinism.py --busy 2         # with two spinning processes beside it

Each protocol runs twice through the session API (``RunRequest(..., sim=True, seed=N)``, the
simulated clock) with the short settings the seeds table uses (benchmarks/scores.py ``LIGHT``).
The two run files are compared: every numeric dataset (streams, images, events' values),
the analysis result and the world's recorded truth. Wall-clock metadata (start and end times,
hosts, paths, the recorder's wall-clock flush points) is not compared: it is meant to differ.
Prints one line per protocol with the first difference found; exit 1 when any protocol
differs, a run fails, or nothing ran.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import scores  # noqa: E402  (its LIGHT settings)

# wall time by design: the events' clock columns, and the recorder's flushes (it flushes on a
# wall-clock cadence, so that a crash loses at most a second of what the operator saw)
WALL_FIELDS = ("wall", "host", "created", "started", "finished", "path", "file_time", "flush")


def without_paths(result):
    """The analysis result without the files it names (a calibration file's path has the run's
    time in it)."""
    if isinstance(result, dict):
        return {k: without_paths(v) for k, v in result.items() if not k.endswith(("_file", "_path"))}
    if isinstance(result, list):
        return [without_paths(v) for v in result]
    return result


def datasets(path: Path) -> dict:
    """Every numeric dataset of a run file, by its path in the file."""
    import h5py
    import numpy as np

    out = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and not any(w in name for w in WALL_FIELDS):
            value = obj[()]
            if isinstance(value, np.ndarray) and value.dtype.kind in "fiub":
                out[name] = value
            elif isinstance(value, np.ndarray) and value.dtype.names:
                for field in value.dtype.names:
                    if value.dtype[field].kind in "fiub" and not any(w in field for w in WALL_FIELDS):
                        out[f"{name}.{field}"] = value[field]

    with h5py.File(path, "r") as f:
        f.visititems(visit)
        out["simulation_truth"] = json.loads(f.attrs.get("simulation_truth", "null"))
    return out


def first_difference(a: dict, b: dict) -> str:
    """'' when the two runs are the same, else the first dataset or key that differs."""
    import numpy as np

    if a.keys() != b.keys():
        return f"datasets {sorted(a.keys() ^ b.keys())[:3]}"
    for name in sorted(a):
        x, y = a[name], b[name]
        if isinstance(x, np.ndarray):
            if x.shape != y.shape or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
                return f"dataset {name}"
        elif x != y:
            return f"{name}"
    return ""


def run(protocol: str, seed: int, out: Path) -> tuple[str, dict, dict | None]:
    from capillab.daq.output import clean
    from capillab.daq.session import RunRequest, run_session

    o = run_session(RunRequest(protocol, sim=True, seed=seed, out_dir=str(out), assume_yes=True,
                               overrides=scores.LIGHT.get(protocol, {})))
    if o.status != "completed":
        return f"{o.status}: {(o.reason or '')[:80]}", {}, None
    return "", datasets(Path(o.run_file)), without_paths(json.loads(json.dumps(clean(o.analysis), default=str)))


def main() -> int:
    from capillab import protocols

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-p", "--protocol", action="append", help="protocol (repeatable; default: all)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--busy", type=int, default=0, help="spinning processes beside the runs")
    args = ap.parse_args()
    names = args.protocol or list(protocols.PROTOCOLS)
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    differ = failed = same = 0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for name in names:
                first = run(name, args.seed, Path(tmp) / name / "a")
                second = run(name, args.seed, Path(tmp) / name / "b")
                problem = first[0] or second[0]
                if problem:
                    failed += 1
                    print(f"{name:32s} FAILED  {problem}")
                    continue
                diff = first_difference(first[1], second[1]) or (
                    "analysis result" if first[2] != second[2] else "")
                if diff:
                    differ += 1
                print(f"{name:32s} {'DIFFERS ' + diff if diff else 'same'}  ({len(first[1])} datasets)")
                same += not diff
    finally:
        for s in spinners:
            s.kill()
            s.wait()
    print(f"{same} of {len(names)} protocols gave the same run twice with seed {args.seed}; "
          f"{differ} differ, {failed} failed (busy {args.busy})")
    return 0 if same and not differ and not failed else 1


if __name__ == "__main__":
    sys.exit(main())
