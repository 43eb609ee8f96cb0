"""The throughput path: `capillab run stream --sim` at 2 x 100 kS/s for 20 s, timed and
CPU-measured from outside, then the file checked for its sample counts.

    python benchmarks/stream.py [--rate 100e3] [--duration 20]
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--rate", type=float, default=100e3)
    p.add_argument("--duration", type=float, default=20.0)
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "capillab.daq.cli", "-q", "run", "stream", "--sim",
                               "--json", "--no-analyze", "--out", out, "--set", f"rate={a.rate}",
                               "--set", f"duration={a.duration}"], capture_output=True, text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        if proc.returncode:
            print(proc.stderr)
            raise SystemExit(proc.returncode)
        path = json.loads(proc.stdout)["run_file"]
        with h5py.File(path, "r") as f:
            for name, g in f["streams"].items():
                t = g["time"][...]
                dt = np.diff(t)
                print(f"{name}: {len(t)} samples, monotonic {bool(np.all(dt > 0))}, "
                      f"gaps {int(np.sum(dt > 1.5 / a.rate))}")
        print(f"wall {wall:.1f} s for {a.duration:g} s of acquisition; CPU {cpu:.1f} s "
              f"= {100 * cpu / wall:.0f} % of one core over the whole process "
              f"(start-up and file checks included)")


if __name__ == "__main__":
    main()
