"""Wall time of a simulated day of ``capillab run granular-evaporation --sim`` (the issue asks
under a minute): the run in a fresh process as a user starts it, its summary and its wall time.
Exit 1 when the run did not complete (nothing measured)."""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], help="protocol settings, as for capillab run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "capillab.daq.cli", "run", "granular-evaporation", "--sim",
               "--seed", str(args.seed), "--out", out] + [x for s in args.set for x in ("--set", s)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    print(p.stdout.strip())
    if p.returncode != 0:
        print(f"run failed (exit {p.returncode}): {p.stderr.strip()[-500:]}")
        sys.exit(1)
    print(f"a simulated day in {wall:.1f} s of wall time (seed {args.seed}; target < 60 s)")


if __name__ == "__main__":
    main()
