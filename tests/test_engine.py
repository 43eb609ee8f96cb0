"""The acquisition engine: exact high-rate streams, pause/resume, interlock timing, taps."""
import json
import re
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from clirun import run_cli as cli
from conftest import PULL_OFF_FAST

from capillab.daq.taps import RingBuffer

# The commands run in this process (tests/clirun.py) except where the process is the point: the
# SIGUSR1 pause and the kill -9 below start a real ``capillab run`` child.


def test_stream_records_exactly_rate_times_duration(tmp_path):
    code, out, err = cli("run", "stream", "--sim", "--json", "--out", str(tmp_path), "--set", "rate=20kHz",
                         "--set", "duration=1.5s")
    assert code == 0, err
    r = json.loads(out)
    for name in ("ai0", "ai1"):
        c = r["analysis"]["channels"][name]
        assert c["samples"] == 30000 and c["gaps"] == 0 and c["monotonic"]
        assert c["rate"] == pytest.approx(20e3, rel=1e-6)
    with h5py.File(r["run_file"], "r") as f:
        t0 = f["streams/ai0/time"][...]
        t1 = f["streams/ai1/time"][...]
        assert np.array_equal(t0, t1)                  # one time base for both channels
        assert f["streams/ai0"].attrs["rate"] == pytest.approx(20e3, rel=1e-6)
        assert f["streams/ai0/value"].attrs["units"] == "V"


def test_stream_rejects_unknown_channels(tmp_path):
    code, out, err = cli("run", "stream", "--sim", "--json", "--out", str(tmp_path), "--set", "channels=ai0,ai7",
                         "--set", "duration=0.2")
    assert code == 1 and "no channel 'ai7'" in json.loads(out)["reason"]


def _events(path):
    try:
        with h5py.File(path, "r", swmr=True) as f:
            return [(float(e["time"]), e["kind"].decode(), e["detail"].decode()) for e in f["events"][...]]
    except OSError:
        return []


def test_pause_and_resume_during_a_pull_off(tmp_path):
    # signals come on the wall clock: the simulated bench keeps a pace (six times real time; a
    # pause keeps the wall clock's, so the pause lasts as long in both)
    proc = subprocess.Popen([sys.executable, "-m", "capillab.daq.cli", "run", "pull-off", "--sim", "--speed", "6",
                             "--json", "--out", str(tmp_path), "--set", "cycles=1", *PULL_OFF_FAST],
                            stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    path = None
    while True:                                        # follow the live SWMR file
        assert time.monotonic() < deadline, "no retract event seen"
        files = list(tmp_path.glob("*.h5"))
        if files:
            path = files[0]
            if any(k == "retract" for _, k, _ in _events(path)):
                break
        time.sleep(0.05)
    time.sleep(0.2)                                    # 1.2 s into the retract at x6
    proc.send_signal(signal.SIGUSR1)
    time.sleep(0.8)
    proc.send_signal(signal.SIGUSR1)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    r = json.loads(out)
    assert r["status"] == "completed"
    ev = {k: t for t, k, _ in _events(path) if k in ("pause", "resume")}
    assert ev["resume"] - ev["pause"] > 0.6
    with h5py.File(path, "r") as f:
        tf = f["streams/force/time"][...]
        tp = f["streams/stage_position/time"][...]
        pos = f["streams/stage_position/value"][...]
    held = (tp > ev["pause"] + 0.05) & (tp < ev["resume"] - 0.05)
    assert held.sum() > 50                              # sensors kept recording while paused
    assert np.ptp(pos[held]) < 1e-7                     # the stage held where it was
    assert np.max(np.diff(tf[(tf > ev["pause"]) & (tf < ev["resume"])])) < 0.1
    a = r["analysis"]
    assert a["paused_cycles"] == [0]
    with h5py.File(path, "r") as f:
        beam = json.loads(f.attrs["simulation_truth"])["parts"]["beam_stiffness"]
    # the driver uses the beam's nominal stiffness; the world's beam is drawn off it
    corrected = a["pull_off_force"][0] * beam["true"] / beam["nominal"]
    assert corrected == pytest.approx(a["model_pull_off_force"], rel=0.03)


def test_force_interlock_stops_within_50_ms(tmp_path):
    code, out, err = cli("run", "pull-off", "--sim", "--json", "--out", str(tmp_path), "--set", "cycles=1",
                         "--set", "force_limit=150uN", "--no-analyze")
    assert code == 1
    r = json.loads(out)
    details = [d for _, k, d in _events(r["run_file"]) if k == "interlock"]
    assert details
    m = re.search(r"crossing sample t=([\d.]+) s, stop sent t=([\d.]+) s", details[0])
    t_cross, t_stop = float(m.group(1)), float(m.group(2))
    assert 0 <= t_stop - t_cross < 0.05


def test_ring_buffer_wraps_and_keeps_the_latest():
    ring = RingBuffer(capacity=10)
    ring.extend(np.arange(7), np.arange(7) * 10)
    ring.extend(np.arange(7, 13), np.arange(7, 13) * 10)
    t, v = ring.snapshot()
    assert list(t) == list(range(3, 13)) and list(v) == [x * 10 for x in range(3, 13)]
    assert ring.total == 13
    ring.extend(np.arange(13, 40), np.arange(13, 40))   # a block larger than the ring
    t, _ = ring.snapshot(last=4)
    assert list(t) == [36, 37, 38, 39]
    assert ring.total == 40


def test_taps_feed_subscribers_from_the_recorder(tmp_path):
    from capillab.daq.recorder import RunRecorder

    rec = RunRecorder(tmp_path / "t.h5", "stream", {}, {"x": "V"})
    ring = rec.taps.subscribe("x", capacity=100)
    rec.record_block("x", np.arange(250.0), np.ones(250))
    rec.event("step", detail="hello")
    t, v = ring.snapshot()
    assert len(t) == 100 and t[-1] == 249.0
    assert rec.taps.events[-1][1] == b"step"
    rec.close("completed")
    with h5py.File(tmp_path / "t.h5", "r") as f:
        assert f["streams/x/value"].shape == (250,)       # the tap never took samples from the file


def test_kill_9_during_a_run_leaves_an_unfinished_but_readable_file(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "capillab.daq.cli", "run", "stream", "--sim", "--realtime", "--out",
                             str(tmp_path), "--set", "rate=10kHz", "--set", "duration=60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60

    def acquiring():
        files = list(tmp_path.glob("*.h5"))
        return bool(files) and any(k == "step" for _, k, _ in _events(files[0]))

    while not acquiring():
        assert time.monotonic() < deadline
        time.sleep(0.05)
    started = time.monotonic()
    time.sleep(1.5)                                    # three flushes (every 0.5 s) into the stream
    proc.kill()
    killed_after = time.monotonic() - started
    proc.wait()
    path = list(tmp_path.glob("*.h5"))[0]
    code, out, err = cli("info", str(path), "--json")
    assert code == 0 and json.loads(out)["status"] == "running" and "unfinished" in json.loads(out)["note"]
    code, out, err = cli("analyze", str(path), "--json")
    assert code == 0 and "unfinished" in err
    samples = json.loads(out)["channels"]["ai0"]["samples"]
    assert samples >= (killed_after - 1.0) * 10e3 - 2000      # at most about a second lost
    assert json.loads(out)["channels"]["ai0"]["gaps"] == 0


def test_bench_interlock_table_applies_to_any_protocol(tmp_path):
    bench = tmp_path / "bench.toml"
    bench.write_text("""
[instruments.x]
driver = "simulated-ai"
[interlocks.ai0]
max = "0.5 V"
""")
    code, out, err = cli("run", "stream", "--bench", str(bench), "--out", str(tmp_path))
    assert code == 1 and "only inside" in err + out
    bad = tmp_path / "bad.toml"
    bad.write_text('[instruments.x]\ndriver = "simulated-ai"\n[interlocks.ai0]\nmax = "fast"\n')
    code, out, err = cli("run", "stream", "--bench", str(bad), "--out", str(tmp_path))
    assert code == 2 and "interlocks.ai0.max" in err


def test_lkg_storage_mode_at_20us(tmp_path):
    code, out, err = cli("run", "stream", "--sim", "--json", "--out", str(tmp_path), "--set", "source=lkg",
                         "--set", "rate=50kHz", "--set", "duration=1.5")
    assert code == 0, err
    c = json.loads(out)["analysis"]["channels"]["displacement"]
    assert c["samples"] == 75000 and c["monotonic"]
    assert c["rate"] == pytest.approx(50e3, rel=1e-6)
    assert c["gaps"] == 1                      # two storage runs (65536 + 9464 points)
    assert 5e-9 < c["std"] < 20e-9             # the LK-G10's 10 nm noise on a resting beam
