"""Pairs per second of analysis.pair_forces on one core (issue 31 asks >= 1e6 for Soulie's law
and the table model): random pendular bridges between sand grains (R 0.1-0.5 mm, V/R^3 within
the default table's range, theta 0-40 deg, gaps up to past rupture)."""
from __future__ import annotations

import argparse
import math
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
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    data = pairs(args.pairs, rng)
    t0 = time.perf_counter()
    table = PairTable.build()
    print(f"table built by the non-pinned solver in {time.perf_counter() - t0:.1f} s, "
          f"interpolation error {100 * table.error:.2f} % of the contact force")
    for model in ("soulie", "sphere-sphere", "israelachvili", "table"):
        best = math.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = pair_forces(*data, model=model, table=table)
            best = min(best, time.perf_counter() - t0)
        print(f"{model:<14} {args.pairs / best / 1e6:6.2f} M pairs/s  "
              f"({int(out.bonded.sum())} of {args.pairs} bonded)")


if __name__ == "__main__":
    main()
