"""A command of the README's Quick start on a busy machine: N processes spin (``while True:
pass``) beside it for its whole run; prints its wall time and exit code per load.

    python benchmarks/load.py                      # the test command, with 0 and 4 spinners
    python benchmarks/load.py --busy 0 2 4 8 --command "capillab run pull-off --sim"

Exit 1 when the command failed at any load or nothing ran.
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def quick_start(n: int) -> str:
    """The n-th command (1 or 2) of the README's Quick start, without its install step."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Quick start\s+```bash\n(.*?)```", text, re.S).group(1)
    line = [ln for ln in block.splitlines() if ln.strip()][n - 1]
    return line.split("&&", 1)[1].strip() if "&&" in line else line


def timed(command: str, busy: int) -> tuple[float, int, str]:
    """Wall time, exit code and the last lines of the output (what failed, when it did)."""
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
    try:
        t0 = time.monotonic()
        p = subprocess.run(command, shell=True, cwd=ROOT, capture_output=True, text=True)
        return time.monotonic() - t0, p.returncode, "\n".join((p.stdout + p.stderr).splitlines()[-15:])
    finally:
        for s in spinners:
            s.kill()
            s.wait()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--busy", type=int, nargs="+", default=[0, 4], help="numbers of spinning processes")
    p.add_argument("--command", default=None, help="default: the README's test command")
    args = p.parse_args()
    command = args.command or quick_start(2)
    print(f"command: {command}")
    bad = 0
    for n in args.busy:
        wall, rc, tail = timed(command, n)
        bad += rc != 0
        print(f"{n:2d} busy processes: {wall:7.1f} s wall, exit {rc}")
        if rc != 0:
            print(tail)
    return 1 if bad or not args.busy else 0


if __name__ == "__main__":
    raise SystemExit(main())
