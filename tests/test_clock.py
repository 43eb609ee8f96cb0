"""The run's clock (capillab.clock): simulated time advances only when the run waits, fires
its timers at their own times, paces to the wall clock on request; the in-process links
deliver replies at their modelled times; no module keeps its own wall clock where the run's
is meant; the same seed gives the same run."""
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from capillab import clock, loopback
from capillab.clock import SimulatedClock

ROOT = Path(__file__).resolve().parents[1]


def test_simulated_time_moves_only_when_waiting():
    c = SimulatedClock(start=10.0)
    t0 = c.now()
    sum(i * i for i in range(200000))                 # computation takes no simulated time
    assert c.now() == t0
    c.sleep(0.25)
    assert c.now() == pytest.approx(t0 + 0.25)
    c.sleep_until(t0 + 0.1)                            # the past: nothing happens
    assert c.now() == pytest.approx(t0 + 0.25)


def test_timers_fire_in_order_at_their_own_times():
    c = SimulatedClock(start=0.0)
    seen = []
    a = c.every(0.1, lambda: seen.append(("a", round(c.now(), 9))))
    c.every(0.25, lambda: seen.append(("b", round(c.now(), 9))))
    c.sleep(0.5)
    # two timers due at the same instant fire in the order they were scheduled
    assert seen == [("a", 0.1), ("a", 0.2), ("b", 0.25), ("a", 0.3), ("a", 0.4), ("b", 0.5), ("a", 0.5)]
    a.cancel()
    seen.clear()
    c.sleep(0.3)
    assert seen == [("b", 0.75)]


def test_a_timer_that_sleeps_does_not_lose_the_outer_wait():
    c = SimulatedClock(start=0.0)
    c.every(0.1, lambda: c.sleep(0.05))                # a duty that itself waits
    c.sleep(0.3)
    assert c.now() >= 0.3


def test_pacing_follows_the_wall_clock_and_falls_behind_instead_of_rushing():
    c = SimulatedClock(start=0.0, speed=10.0)
    w0 = time.monotonic()
    c.sleep(1.0)                                        # 1 simulated s at x10: 0.1 wall s
    assert 0.09 <= time.monotonic() - w0 < 0.5
    c.set_speed(1.0)
    time.sleep(0.3)                                     # the computer was busy for 0.3 s
    w1 = time.monotonic()
    c.sleep(0.05)                                       # behind: no waiting, the lag is counted
    assert time.monotonic() - w1 < 0.05 and c.lag >= 0.2


def test_installed_clock_is_the_process_clock():
    c = SimulatedClock(start=5.0)
    with clock.using(c):
        assert clock.now() == 5.0 and clock.simulated()
        clock.sleep(1.0)
        assert clock.now() == 6.0
    assert not clock.simulated() and abs(clock.now() - time.monotonic()) < 1.0


def test_a_loopback_reply_arrives_after_latency_and_line_time():
    from capillab.drivers.errors import ConnectionFailed, InstrumentTimeout
    from capillab.drivers.transport import open_transport
    from capillab.simulators.server import LoopbackServer

    class Echo:
        def feed(self, data):
            return b"" if data.startswith(b"quiet") else data.upper()

    c = SimulatedClock(start=0.0)
    with clock.using(c):
        server = LoopbackServer(Echo(), latency=1e-3, baudrate=9600)
        t = open_transport(server.url, timeout=0.5)
        t.write(b"hello\r")
        t0 = c.now()
        assert t.read_until(b"\r") == b"HELLO\r"
        # 6 bytes out, 1 ms, 6 bytes back at 9600 baud (10 bits a byte)
        assert c.now() - t0 == pytest.approx(1e-3 + 12 * 10 / 9600, rel=1e-9)
        t.write(b"quiet\r")
        t1 = c.now()
        with pytest.raises(InstrumentTimeout):
            t.read_until(b"\r")
        assert c.now() - t1 == pytest.approx(0.5)      # the timeout in simulated seconds, exactly
        server.stop()
        with pytest.raises(ConnectionFailed, match="no simulated instrument is served"):
            open_transport(server.url)
        with pytest.raises(loopback.LinkClosed):
            loopback.connect(server.name)


def test_no_module_keeps_its_own_wall_clock():
    """Time comes from capillab.clock; the wall clock is kept only where it is meant, each
    place saying why: served simulators' socket loops, the recorder's flush cadence, the
    window's paint budget and its image worker's frame interval, SWMR retries on a file another
    process writes, the time Surface Evolver (another program) took."""
    allowed = {"src/capillab/clock.py", "simulators/server.py", "daq/recorder.py", "daq/gui/window.py",
               "daq/gui/live_image.py", "analysis/runfile.py", "analysis/evolver.py"}
    pattern = re.compile(r"\btime\.(monotonic|sleep|perf_counter)\(")
    hits = []
    for folder in ("drivers", "simulators", "daq", "protocols", "analysis", "src"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            if rel in allowed:
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if pattern.search(line):
                    hits.append(f"{rel}:{n}: {line.strip()}")
    assert hits == []


def test_no_simulator_draws_from_an_unseeded_generator():
    """A simulated world's noise comes from its seed: ``default_rng()`` without one (or numpy's
    and the standard library's global generators) would make the same seed give another run.
    The acoustic world's microphone and base sensor once drew from ``default_rng()``."""
    pattern = re.compile(r"default_rng\(\s*\)|\bnp\.random\.(normal|uniform|rand|randn|random|standard_normal)\("
                         r"|\brandom\.(random|gauss|uniform|randint)\(")
    hits = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
            for path in sorted((ROOT / "simulators").rglob("*.py"))
            for n, line in enumerate(path.read_text().splitlines(), 1) if pattern.search(line)]
    assert hits == []


def _streams(path):
    import h5py

    with h5py.File(path, "r") as f:
        return {name: (f["streams"][name]["time"][:], f["streams"][name]["value"][:]) for name in f["streams"]}


QUICK = {"cycles": "1", "dwell": "0.05 s", "retract_speed": "300 um/s", "retract_distance": "0.42 mm"}


def test_the_same_seed_gives_the_same_run_even_with_the_cores_busy(tmp_path):
    from capillab.daq.session import RunRequest, run_session

    def run(sub):
        out = run_session(RunRequest("pull-off", sim=True, seed=3, overrides=QUICK, out_dir=str(tmp_path / sub)))
        assert out.status == "completed", out.reason
        return out

    first = run("a")
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        second = run("b")                       # both cores busy beside it
    finally:
        for s in spinners:
            s.kill()
            s.wait()
    a, b = _streams(first.run_file), _streams(second.run_file)
    assert a.keys() == b.keys() and a
    for name in a:
        assert np.array_equal(a[name][0], b[name][0]) and np.array_equal(a[name][1], b[name][1]), name
    assert first.analysis["pull_off_force"] == second.analysis["pull_off_force"]
