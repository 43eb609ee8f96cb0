"""Every protocol against its served simulated bench, the way a user reaches one: the bench
file ``capillab sim serve BENCH`` prints, ``capillab check --bench FILE --connect``, then
``capillab run PROTOCOL --bench FILE --yes``, after the bench has sat idle (10 s by default).
Served benches run on the wall clock, so this takes minutes.

    python benchmarks/served_benches.py [--idle 10] [PROTOCOL ...]

Prints, per protocol, the time the first reply took (``check --connect``), the run's wall time
and its status; exits 1 if any failed or none was tried.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

END = "# end of bench file"

#: a served bench keeps the wall clock: a protocol whose default runs for hours gets a short run
WALL_CLOCK_SETTINGS = {
    "granular-evaporation": ["--set", "duration=90s", "--set", "mass_interval=5s",
                             "--set", "frame_interval=15s", "--set", "settle=1s"],
}


def cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "capillab.daq.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def serve(bench: str, path: str):
    with open(path, "w") as out:            # the child writes through its own copy of the descriptor
        proc = subprocess.Popen([sys.executable, "-m", "capillab.daq.cli", "sim", "serve", bench], stdout=out,
                                stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        with open(path) as f:
            if END in f.read():
                return proc
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"sim serve {bench}: no complete bench file within 60 s")


def one(protocol: str, bench: str, idle: float, folder: str) -> bool:
    path = os.path.join(folder, f"{bench}.toml")
    proc = serve(bench, path)
    try:
        time.sleep(idle)
        t0 = time.monotonic()
        check = cli("check", "--bench", path, "--connect")
        t_check = time.monotonic() - t0
        if check.returncode != 0:
            print(f"{protocol:30s} {bench:26s} check FAILED ({t_check:.1f} s): "
                  f"{(check.stdout + check.stderr).strip().splitlines()[-1][:100]}")
            return False
        t0 = time.monotonic()
        try:
            run = cli("run", protocol, "--bench", path, "--yes", "--json", "--out", folder,
                      *WALL_CLOCK_SETTINGS.get(protocol, []))
        except subprocess.TimeoutExpired as exc:
            print(f"{protocol:30s} {bench:26s} run FAILED: no end within {exc.timeout:g} s")
            return False
        wall = time.monotonic() - t0
        try:
            out = json.loads(run.stdout)
        except json.JSONDecodeError:
            out = {"status": "no JSON", "reason": run.stderr.strip().splitlines()[-1:]}
        ok = run.returncode == 0 and out.get("status") == "completed"
        why = "" if ok else f": {str(out.get('reason') or out.get('analysis_error'))[:100]}"
        print(f"{protocol:30s} {bench:26s} check {t_check:5.1f} s, run {wall:6.1f} s {out.get('status')}{why}")
        return ok
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(10)


def main() -> int:
    from capillab import protocols

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("protocols", nargs="*")
    p.add_argument("--idle", type=float, default=10.0, help="seconds the served bench sits idle first")
    p.add_argument("--keep", metavar="DIR", help="write the bench files and run files here and keep them "
                                                 "(by default a temporary folder, removed at the end)")
    args = p.parse_args()
    names = args.protocols or list(protocols.PROTOCOLS)
    failed = tried = 0
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.keep or scratch
        os.makedirs(folder, exist_ok=True)
        for name in names:
            tried += 1
            failed += not one(name, protocols.load(name).BENCH, args.idle, folder)
    print(f"{tried - failed} of {tried} protocols completed on their served benches")
    return 1 if failed or not tried else 0


if __name__ == "__main__":
    raise SystemExit(main())
