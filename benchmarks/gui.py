"""The live window's speed (issue 14): two 100 kS/s streams and the simulated camera feed
the recorder's taps from an acquisition thread, as a harmonic run does, while the window
refreshes. Prints:

- the plot refresh rate (redraws/s; the target is at least 30),
- the GUI event-loop latency (lateness of a 5 ms timer; the target is a 99th percentile of
  at most 50 ms),
- the CPU the window adds (GUI-thread CPU time over wall time) on top of the acquisition
  thread's own,
- the acquisition thread's longest gap between blocks (what the engine's sample watchdog
  would see; the window shares the interpreter with it).

    QT_QPA_PLATFORM=offscreen python benchmarks/gui.py [--seconds 10] [--rate 100000]

The camera frame rate is 25 frames/s (assumed; the simulated camera renders on demand).
"""
from __future__ import annotations

import argparse
import os
import threading
import time

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("QT_LOGGING_RULES", "qt.qpa.*=false")

import numpy as np  # noqa: E402


class _Recorder:
    def __init__(self):
        from capillab.daq.taps import Taps

        self.taps = Taps()
        self.t0 = time.monotonic()

    def clock(self):
        return time.monotonic() - self.t0


class _Ctx:
    """What the window's live source reads from a RunContext."""

    def __init__(self):
        from capillab.daq.interlocks import Interlocks

        self.recorder = _Recorder()
        self.interlocks = Interlocks()
        self.interlocks.add("force", -2e-3, 2e-3, "FT-S270 rating")
        self.settings = {}
        self.sample = {}

    def clock(self):
        return self.recorder.clock()

    def run_time(self, t):
        return t - self.recorder.t0

    def record_frame(self, camera, frame):
        pass


def acquire(ctx, cam, rate: float, stop: threading.Event, stats: dict, camera_fps: float = 25.0):
    block = int(rate / 100)                  # 10 ms blocks, as the harmonic protocol's
    n = 0
    next_frame = time.monotonic()
    last = time.monotonic()
    gaps = []
    c0 = time.thread_time()
    while not stop.is_set():
        t = (n + np.arange(block)) / rate
        ctx.recorder.taps.feed("displacement", t, 0.5e-6 * np.sin(2 * np.pi * 10 * t))
        ctx.recorder.taps.feed("force", t, 1e-5 * np.sin(2 * np.pi * 10 * t + 0.3))
        n += block
        now = time.monotonic()
        if now >= next_frame:
            ctx.record_frame("camera", cam.grab())
            next_frame += 1 / camera_fps
        gaps.append(now - last)
        last = now
        time.sleep(max(0.0, n / rate - ctx.clock()))
    stats["acq_cpu"] = time.thread_time() - c0
    stats["max_gap"] = max(gaps[5:]) if len(gaps) > 5 else float("nan")
    stats["samples"] = 2 * n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=100e3)
    args = ap.parse_args(argv)
    from PySide6 import QtCore, QtWidgets

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(["bench"])
    from capillab.daq.gui.sources import LiveSource
    from capillab.daq.gui.window import MainWindow

    win = MainWindow(protocol="harmonic", sim=True)
    win.show()
    ctx = _Ctx()
    src = LiveSource()
    src.attach(ctx, {"displacement": "m", "force": "N"})
    win.source = src
    stop = threading.Event()
    stats: dict = {}
    from capillab.simulators.camera_sim import SimulatedCamera

    cam = SimulatedCamera()
    cam.grab()          # the first frame renders the scene (seconds): before the clock starts
    acq = threading.Thread(target=acquire, args=(ctx, cam, args.rate, stop, stats), daemon=True)
    lateness = []
    probe = QtCore.QTimer()
    probe.setInterval(5)
    state = {"last": None}

    def tick():
        now = time.perf_counter()
        if state["last"] is not None:
            lateness.append(max(0.0, now - state["last"] - 0.005))
        state["last"] = now

    probe.timeout.connect(tick)
    probe.start()
    acq.start()
    time.sleep(0.2)
    r0, c0, w0 = win.refreshes, time.thread_time(), time.perf_counter()
    QtCore.QTimer.singleShot(int(args.seconds * 1000), app.quit)
    app.exec()
    wall = time.perf_counter() - w0
    gui_cpu = time.thread_time() - c0
    stop.set()
    acq.join()
    redraws = (win.refreshes - r0) / wall
    lat = np.array(lateness) * 1e3
    print(f"streams: 2 x {args.rate / 1e3:g} kS/s, camera 25 frames/s, {wall:.1f} s, "
          f"{stats['samples'] / wall / 1e3:.0f} kS/s fed")
    print(f"plot refresh rate:       {redraws:.1f} redraws/s (target >= 30)")
    print(f"event-loop latency:      p50 {np.percentile(lat, 50):.1f} ms, p99 {np.percentile(lat, 99):.1f} ms, "
          f"max {lat.max():.1f} ms (target p99 <= 50 ms)")
    print(f"window CPU:              {100 * gui_cpu / wall:.0f} % of one core "
          f"(acquisition thread {100 * stats['acq_cpu'] / wall:.0f} %)")
    print(f"refresh code alone:      {1e3 * win.refresh_seconds / max(win.refreshes, 1):.1f} ms per refresh")
    print(f"acquisition longest gap: {1e3 * stats['max_gap']:.1f} ms between 10 ms blocks")
    if stats["samples"] == 0 or win.refreshes == r0 or not np.isfinite(stats["max_gap"]):
        print("nothing measured: the feeder fed no samples or the window never refreshed")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
