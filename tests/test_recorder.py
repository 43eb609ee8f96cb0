"""Run files: SWMR writing, a killed writer leaves a readable file, names never collide."""
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

from capillab.analysis.runfile import RunFileError, read_run
from capillab.daq.recorder import RunRecorder, unique_run_path


def test_layout_and_final_status(tmp_path):
    path = unique_run_path(tmp_path, "pull-off")
    rec = RunRecorder(path, "pull-off", {"operator": "ana", "sample": {"liquid": "water"}},
                      {"force": "N", "stage_position": "m"})
    for i in range(10):
        rec.record("force", i * 0.01, -1e-4 * i)
    rec.record_block("stage_position", np.arange(5) * 0.1, np.arange(5) * 1e-6)
    rec.event("contact", cycle=0, detail="force -1e-4 N")
    rec.close("completed", results={"pull_off_force": [1e-4, 2e-4], "units": {"pull_off_force": "N"}})
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "completed"
        assert f.attrs["format_version"] == "1.2"
        assert f["streams/force/value"].attrs["units"] == "N"
        assert f["streams/force"].attrs["rate"] == pytest.approx(100.0)
        assert f["streams/force/value"].shape == (10,)
        assert f["events"][0]["kind"] == b"contact"
        assert np.isnan(f["events"][0]["value"]) and f["events"][0]["units"] == b""
        assert f["flush_points"].attrs["columns"] == '["time", "force", "stage_position"]'
        assert list(f["flush_points"][-1][1:]) == [10, 5]
        assert list(f["results/pull_off_force"][...]) == pytest.approx([1e-4, 2e-4])
    run = read_run(path)
    assert run.meta("sample") == {"liquid": "water"}
    assert run.results["units"]["pull_off_force"] == "N"


def test_live_reader_follows_the_swmr_file(tmp_path):
    path = tmp_path / "live.h5"
    rec = RunRecorder(path, "stream", {}, {"x": "V"}, flush_interval=0.0)
    rec.record("x", 0.0, 1.0)
    rec.flush()
    with h5py.File(path, "r", swmr=True) as f:
        ds = f["streams/x/value"]
        assert ds.shape == (1,)
        rec.record("x", 0.1, 2.0)
        rec.flush()
        ds.refresh()
        assert ds.shape == (2,)
    rec.close("completed")


def test_kill_9_leaves_a_readable_file_with_everything_flushed(tmp_path):
    path = tmp_path / "crash.h5"
    script = textwrap.dedent(f"""
        import sys, time
        from capillab.daq.recorder import RunRecorder
        rec = RunRecorder({str(path)!r}, "pull-off", {{}}, {{"force": "N"}}, flush_interval=0.2)
        for i in range(500):
            rec.record("force", i * 1e-3, float(i))
        rec.event("contact", cycle=0)
        rec.flush()
        print("flushed", flush=True)
        for i in range(500, 100000):
            rec.record("force", i * 1e-3, float(i))
            time.sleep(0.0005)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "flushed"
    time.sleep(0.3)                  # past one more flush at the cadence (0.2 s), while it writes
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # HDF5 leaves the dead writer's open flag set: a plain h5py open fails, a SWMR reader opens it
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(path, "r")
    with h5py.File(path, "r", swmr=True) as f:
        assert f.attrs["status"] == "running"
        n = f["streams/force/value"].shape[0]
        assert n >= 500
        assert np.array_equal(f["streams/force/value"][:500], np.arange(500.0))
    run = read_run(path)
    assert run.status == "running" and run.unfinished and run.events[0].kind == "contact"
    assert len(run.streams["force"].value) == len(run.streams["force"].time) >= 500
    # the recovered copy opens with no flag at all, says crashed and keeps every flushed sample
    from capillab.daq.recorder import recover

    clean = recover(path)
    with h5py.File(clean, "r") as f:
        assert f.attrs["status"] == "crashed" and "recovered" in f.attrs["reason"]
        assert f["streams/force/value"].shape[0] == len(run.streams["force"].value)
        assert f["streams/force/value"].attrs["units"] == "N"


def test_names_never_overwrite(tmp_path):
    a = unique_run_path(tmp_path, "pull-off")
    b = unique_run_path(tmp_path, "pull-off")
    assert a != b and a.exists() and b.exists()


def test_reading_something_else_is_a_clear_error(tmp_path):
    with pytest.raises(RunFileError, match="no such file"):
        read_run(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(RunFileError, match="not an HDF5 file"):
        read_run(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    with pytest.raises(RunFileError, match="not a capillab run file"):
        read_run(other)
