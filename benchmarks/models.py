"""Speed of the physics models: prints solves per second and curve/map times.

    python benchmarks/models.py
"""
from __future__ import annotations

import math
import time

import numpy as np

from capillab.analysis import lateral, nonpinned, pinned


def timed(fn, repeat=1):
    t0 = time.perf_counter()
    for _ in range(repeat):
        out = fn()
    return (time.perf_counter() - t0) / repeat, out


def main() -> None:
    R, H0, G = 100e-6, 100e-6, 0.072
    V = math.pi * R * R * H0
    gaps = np.linspace(0.7, 1.5, 100) * H0

    n = 100
    dt, _ = timed(lambda: [pinned.solve_bridge(R, h, V, G) for h in gaps[:n]])
    print(f"pinned bridge, cold solves:            {n / dt:8.1f} solves/s")
    dt, curve = timed(lambda: pinned.force_curve(R, gaps, V, G), repeat=3)
    print(f"pinned bridge, 100-point force curve:  {dt * 1e3:8.1f} ms  ({sum(s is not None for s in curve)} solved)")

    sphere = nonpinned.Sphere(0.5e-3)
    th = math.radians(30)
    vol = 5e-11
    dgaps = np.linspace(0, 300e-6, 100)
    k = 20
    dt, _ = timed(lambda: [nonpinned.solve_meniscus(sphere, d, vol, G, th, th) for d in dgaps[::5][:k]])
    print(f"sphere/plane, cold solves:             {k / dt:8.1f} solves/s")
    dt, curve = timed(lambda: nonpinned.force_distance(sphere, dgaps, vol, G, th, th))
    print(f"sphere/plane, 100-point force curve:   {dt * 1e3:8.1f} ms  ({sum(s is not None for s in curve)} solved)")

    alphas = np.logspace(math.log10(40), math.log10(4000), 16)
    masses = np.logspace(math.log10(400), 3, 14)
    dt, _ = timed(lambda: lateral.damping_map(alphas, masses), repeat=5)
    print(f"lateral tau_d map, 16 x 14:            {dt * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
