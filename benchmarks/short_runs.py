"""Are the test suite's short runs complete? Each protocol's run in the every-protocol file checks
(tests/short_runs.py ``every_protocol()``: seed and settings) against a run of the same protocol
and seed with its default settings, both on the simulated bench: the datasets of the default
run's file (HDF5 paths) and its event kinds that the short run's file lacks, and the CPU of each.

    python benchmarks/short_runs.py                     # every protocol (a few minutes of CPU)
    python benchmarks/short_runs.py pull-off harmonic

The file checks validate, export and draw the short runs' files only: a dataset or an event kind
that only a longer run writes would go unchecked. Exit 1 when a run did not complete or a short
run lacks anything. The CPU figures are a guide only: the short run goes first and pays the
process's first use of the protocol's modules and memos.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def inventory(path) -> tuple[set[str], set[str]]:
    """(dataset paths, event kinds) of a run file."""
    import h5py

    from capillab.analysis.runfile import read_run

    paths: set[str] = set()
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: paths.add(name) if isinstance(obj, h5py.Dataset) else None)
    return paths, {e.kind for e in read_run(path).events}


def timed_run(protocol: str, seed, settings: dict, out: Path):
    """(outcome, CPU seconds) of one in-process run on the simulated bench."""
    from capillab.daq.session import RunRequest, run_session

    t0 = time.process_time()
    outcome = run_session(RunRequest(protocol=protocol, sim=True, seed=seed, out_dir=str(out),
                                     assume_yes=True, overrides=dict(settings)))
    return outcome, time.process_time() - t0


def compare(protocol: str, seed, settings: dict, out: Path) -> tuple[str, bool]:
    """One line for the protocol, and whether its short run is complete."""
    short, cpu_short = timed_run(protocol, seed, settings, out / "short")
    full, cpu_full = timed_run(protocol, seed, {}, out / "default")
    if short.status != "completed" or full.status != "completed":
        return f"{protocol}: short {short.status}, default {full.status} ({short.reason or full.reason})", False
    (d_short, k_short), (d_full, k_full) = inventory(short.run_file), inventory(full.run_file)
    missing_d, missing_k = sorted(d_full - d_short), sorted(k_full - k_short)
    line = (f"{protocol:30s} short {cpu_short:5.1f} s  default {cpu_full:5.1f} s CPU  "
            f"{len(d_short)} datasets, {len(k_short)} event kinds")
    if missing_d or missing_k:
        line += f"\n    lacks datasets {missing_d}\n    lacks event kinds {missing_k}"
    return line, not (missing_d or missing_k)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("protocols", nargs="*", help="default: every protocol")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))
    from short_runs import every_protocol

    from capillab import protocols

    plan = every_protocol()
    names = args.protocols or list(protocols.PROTOCOLS)
    unknown = [n for n in names if n not in protocols.PROTOCOLS]
    if unknown:
        print(f"short_runs: unknown protocol {unknown[0]!r}", file=sys.stderr)
        return 2
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            seed, settings = plan.get(name, (1, {}))
            line, complete = compare(name, seed, settings, Path(tmp) / name)
            print(line, flush=True)
            ok = ok and complete
    print("every short run complete" if ok else "some short run is incomplete or failed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
