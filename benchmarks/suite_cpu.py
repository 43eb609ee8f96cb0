"""Where the test suite spends its CPU: per test file, the processor seconds of the test process
and of the subprocesses it waited for (the CLI tests run capillab in children). CPU, unlike wall
time, hardly changes with the machine's load, so this says what a 2-core CI machine will take
even when measured on a busy one.

    python benchmarks/suite_cpu.py                  # the whole suite, serially
    python benchmarks/suite_cpu.py -n 2             # as the README's command runs it
    python benchmarks/suite_cpu.py tests/test_cli.py --top 10

Prints the files by CPU (with the part their subprocesses took), ``--tests N`` the N dearest
tests, the total, and the wall time two perfectly balanced workers would need (total / 2).
Exit 1 when no test ran.

It is also the pytest plugin that measures (``-p suite_cpu`` with benchmarks/ on the path).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_OUT = os.environ.get("CAPILLAB_SUITE_CPU_OUT")
_rows: list[tuple[str, float, float, float]] = []


def _cpu() -> tuple[float, float]:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


def pytest_runtest_protocol(item, nextitem):
    """Time setup, call and teardown of each test together (module fixtures count once, in the
    file's first test)."""
    own0, kids0 = _cpu()
    wall0 = time.monotonic()
    from _pytest.runner import runtestprotocol

    item.ihook.pytest_runtest_logstart(nodeid=item.nodeid, location=item.location)
    runtestprotocol(item, nextitem=nextitem)
    item.ihook.pytest_runtest_logfinish(nodeid=item.nodeid, location=item.location)
    own1, kids1 = _cpu()
    _rows.append((item.nodeid, own1 - own0, kids1 - kids0, time.monotonic() - wall0))
    return True


def pytest_sessionfinish(session, exitstatus):
    if _OUT and _rows:             # one file per process: xdist's workers each write their own
        Path(f"{_OUT}.{os.getpid()}").write_text(json.dumps(_rows))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="*", default=["tests"])
    ap.add_argument("--top", type=int, default=25, help="files to list (default 25)")
    ap.add_argument("--tests", type=int, default=0, help="also list the N dearest tests")
    ap.add_argument("--waits", type=int, default=0,
                    help="also list the N tests that wait longest (wall time beyond their CPU)")
    ap.add_argument("--keep", type=Path, help="write every test's row (nodeid, own, kids, wall) here as JSON")
    ap.add_argument("-n", dest="workers", default="0", help="xdist workers (default 0: serially)")
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp()) / "cpu.json"
    env = dict(os.environ, CAPILLAB_SUITE_CPU_OUT=str(out),
               PYTHONPATH=os.pathsep.join([str(ROOT / "benchmarks"), os.environ.get("PYTHONPATH", "")]))
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", args.workers, "-p", "suite_cpu",
                    "-p", "no:cacheprovider", *args.paths], cwd=ROOT, env=env)
    wall = time.monotonic() - t0
    rows = [row for part in out.parent.glob(out.name + ".*") for row in json.loads(part.read_text())]
    if not rows:
        print("suite_cpu: no test ran", file=sys.stderr)
        return 1
    if args.keep:
        args.keep.write_text(json.dumps(rows))
    by_file: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0, 0])
    for nodeid, own, kids, w in rows:
        f = by_file[nodeid.split("::")[0]]
        f[0] += own + kids
        f[1] += kids
        f[2] += w
        f[3] += 1
    total = sum(v[0] for v in by_file.values())
    print(f"\n{'file':58s} {'tests':>5s} {'cpu s':>8s} {'of kids':>8s} {'wall s':>8s}")
    for name, (cpu, kids, w, n) in sorted(by_file.items(), key=lambda kv: -kv[1][0])[:args.top]:
        print(f"{name:58s} {n:5d} {cpu:8.1f} {kids:8.1f} {w:8.1f}")
    if args.tests:
        print(f"\n{'test':100s} {'cpu s':>8s}")
        for nodeid, own, kids, _w in sorted(rows, key=lambda r: -(r[1] + r[2]))[:args.tests]:
            print(f"{nodeid[:100]:100s} {own + kids:8.1f}")
    if args.waits:
        print(f"\n{'test':100s} {'wait s':>8s}")
        for nodeid, own, kids, w in sorted(rows, key=lambda r: -(r[3] - r[1] - r[2]))[:args.waits]:
            print(f"{nodeid[:100]:100s} {w - own - kids:8.1f}")
        waited = sum(max(0.0, r[3] - r[1] - r[2]) for r in rows)
        print(f"waiting in all: {waited:.0f} s")
    print(f"{len(rows)} tests in {len(by_file)} files: {total:.0f} s of CPU "
          f"({total / 60:.1f} min; two balanced workers: {total / 120:.1f} min), {wall:.0f} s wall "
          f"with {args.workers} workers")
    return 0


if __name__ == "__main__":
    sys.exit(main())
