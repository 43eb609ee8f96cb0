"""Pairs per second of analysis.pair_forces on one core (issue 31 asks >= 1e6 for Soulie's law
and the table model): random pendular bridges between sand grains (R 0.1-0.5 mm, V/R^3 within
the default table's range, theta 0-40 deg, gaps up to past rupture). Exit 1 when nothing was
measured (no pairs, no timing) or, with --strict, when Soulie's law or the table falls below
the target."""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from capillab.analysis.pair_forces import PairTable, pair_forces


def pairs(n: int, rng):
    r1 = rng.uniform(1e-4, 5e-4, n)
    r2 = rng.uniform(1e-4, 5e-4, n)
    rs = 2 * r1 * r2 / (r1 + r2)
    volume = rng.uniform(0.012, 0.09, n) * rs ** 3
    theta = rng.uniform(0.0, math.radians(39.0), n)
    gap = rng.uniform(0.0, 1.2, n) * np.cbrt(volume)
    return r1, r2, gap, volume, theta, np.full(n, 0.072)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--pairs", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--target", type=float, default=1e6, help="pairs/s asked of soulie and table")
    ap.add_argument("--strict", action="store_true", help="exit 1 below the target")
    args = ap.parse_args()
    if args.pairs < 1 or args.repeat < 1:
        print("nothing to measure: --pairs and --repeat must be >= 1")
        sys.exit(1)
    rng = np.random.default_rng(1)
    data = pairs(args.pairs, rng)
    t0 = time.perf_counter()
    table = PairTable.build()
    print(f"table built by the non-pinned solver in {time.perf_counter() - t0:.1f} s, "
          f"interpolation error {100 * table.error:.2f} % of the contact force")
    below, measured = [], 0
    for model in ("soulie", "sphere-sphere", "israelachvili", "table"):
        best = math.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = pair_forces(*data, model=model, table=table)
            best = min(best, time.perf_counter() - t0)
        finite = int(np.isfinite(out.force).sum())
        if not (0 < best < math.inf) or finite == 0:
            print(f"{model:<14} measured nothing ({finite} finite forces)")
            continue
        measured += 1
        rate = args.pairs / best
        verdict = ""
        if model in ("soulie", "table"):
            verdict = "  >= target" if rate >= args.target else f"  BELOW the {args.target:.0e} target"
            if rate < args.target:
                below.append(model)
        print(f"{model:<14} {rate / 1e6:6.2f} M pairs/s  ({int(out.bonded.sum())} of {args.pairs} bonded){verdict}")
    if measured < 4 or (args.strict and below):
        sys.exit(1)


if __name__ == "__main__":
    main()
