"""Damaged, foreign, truncated and crashed run files: opening never hangs, one-line errors with
exit 2, ``runs`` marks bad files, ``recover`` writes a clean ``crashed`` copy, files are 0644 and
``info`` escapes control characters (issue 11, items 7 and 8)."""
import json
import os
import signal
import stat
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from clirun import run_cli

from capillab.analysis import runfile
from capillab.analysis.runfile import RunFileError, read_run
from capillab.daq.recorder import RunRecorder, recover, unique_run_path

STREAMS = {"force": "N", "deflection": "m"}

_WRITER = """
import sys, time
from capillab.daq.recorder import RunRecorder
rec = RunRecorder(sys.argv[1], "pull-off", {"operator": "ana"}, {"force": "N", "deflection": "m"},
                  flush_interval=0.002)
for i in range(int(sys.argv[2])):
    rec.record("force", i * 1e-3, float(i))
    rec.record("deflection", i * 1e-3, -float(i))
rec.event("contact", cycle=0, detail="crash test")
rec.flush()
print("flushed", flush=True)
time.sleep(60)
"""


def crashed_file(path, samples=1500):
    """A run file whose writer was killed with SIGKILL after a flush (HDF5 keeps its
    open-for-write flag set)."""
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path), str(samples)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "flushed"
    finally:
        proc.kill()
        proc.wait()
    return path


def closed_file(path, operator="ana", samples=1500):
    rec = RunRecorder(path, "pull-off", {"operator": operator}, STREAMS)
    t = np.arange(samples) * 1e-3
    rec.record_block("force", t, t)
    rec.record_block("deflection", t, -t)
    rec.event("contact", cycle=0)
    rec.close("completed")
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    return {"closed": closed_file(d / "closed.h5"), "crashed": crashed_file(d / "crashed.h5")}


def one_line(err):
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


def head(src, dst, n):
    dst.write_bytes(src.read_bytes()[:n])
    return dst


# --- opening never hangs ------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["closed", "crashed"])
def test_first_kilobyte_of_a_run_file_is_exit_2_at_once(files, tmp_path, kind):
    bad = head(files[kind], tmp_path / "head.h5", 1024)
    for cmd in ("info", "analyze"):
        code, out, err = run_cli(cmd, str(bad))
        assert code == 2 and out == ""
        # the file's size gives it away at once: not the SWMR copy's deadline ("no SWMR read
        # within ..."), whose wait is what a hang would be; wall-clock bounds belong to benchmarks
        assert "truncated file (1024 bytes" in one_line(err)
        assert "no SWMR read" not in err


@pytest.mark.parametrize("kind", ["closed", "crashed"])
def test_truncated_anywhere_is_a_clear_error(files, tmp_path, kind, monkeypatch):
    # a crashed file's writer flag makes a truncated file look like a live one caught mid-write,
    # retried for TRUNCATION_RETRY (0.2 s) before it is called truncated: 20 ms do the same here
    monkeypatch.setattr(runfile, "TRUNCATION_RETRY", 0.02)
    size = files[kind].stat().st_size
    for n in (9, 100, size // 2, size - 1):
        bad = head(files[kind], tmp_path / f"cut{n}.h5", n)
        t0 = time.monotonic()
        with pytest.raises(RunFileError, match="truncated|not a readable HDF5|not an HDF5"):
            read_run(bad)
        assert time.monotonic() - t0 < 2.0


def test_bad_inputs_each_give_one_line(tmp_path):
    (tmp_path / "text.h5").write_text("time,force\n0,1\n")
    (tmp_path / "empty.h5").write_bytes(b"")
    (tmp_path / "sig.h5").write_bytes(runfile.HDF5_SIGNATURE + bytes(range(256)) * 4)
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = np.arange(3)
        f.attrs["format"] = "someone-else"
    (tmp_path / "folder.h5").mkdir()
    cases = {"text.h5": "not an HDF5 file", "empty.h5": "empty file", "sig.h5": "not a readable HDF5",
             "foreign.h5": "not a capillab run file", "folder.h5": "not a file",
             "missing.h5": "no such file"}
    for name, message in cases.items():
        with pytest.raises(RunFileError, match=message):
            read_run(tmp_path / name)
    code, _, err = run_cli("info", str(tmp_path / "foreign.h5"))
    assert code == 2 and "not a capillab run file" in one_line(err)


def test_foreign_file_left_open_by_a_dead_writer(tmp_path):
    """A SWMR file of someone else's, writer killed: read through the child, refused by format."""
    path = tmp_path / "foreign-live.h5"
    script = ("import sys, time, h5py\n"
              "f = h5py.File(sys.argv[1], 'w', libver='latest')\n"
              "f.create_dataset('x', shape=(0,), maxshape=(None,), dtype='f8', chunks=(16,))\n"
              "f.swmr_mode = True\nf.flush()\nprint('ok', flush=True)\ntime.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", script, str(path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ok"
    proc.kill()
    proc.wait()
    with pytest.raises(OSError):
        h5py.File(path, "r")
    with pytest.raises(RunFileError, match="not a capillab run file"):
        read_run(path)


def test_a_swmr_read_that_hangs_is_killed_at_its_deadline(files, monkeypatch):
    """Stands in for HDF5 spinning on damaged metadata under SWMR (issue 11): a child that never
    returns is killed at the deadline and the file is reported damaged."""
    monkeypatch.setattr(runfile, "_CHILD", "import time\nprint('ready', flush=True)\ntime.sleep(60)\n")
    t0 = time.monotonic()
    with pytest.raises(RunFileError, match="damaged file .no SWMR read within 0.2 s"):
        read_run(files["crashed"], timeout=0.2)
    assert time.monotonic() - t0 < 3.0
    read_run(files["closed"], timeout=0.2)        # a closed file never goes through the child


def test_the_deadline_starts_once_the_swmr_reader_is_ready(files, tmp_path, monkeypatch):
    """Starting Python and h5py is not what hangs: a reader slow to start (a busy computer) is
    given its deadline from the moment it is ready (this one takes 0.6 s to be ready, then
    ends at once, well within its 0.5 s)."""
    monkeypatch.setattr(runfile, "_CHILD", "import time\ntime.sleep(0.6)\nprint('ready', flush=True)\n")
    runfile.swmr_copy(files["crashed"], tmp_path / "copy.h5", timeout=0.5)     # no RunFileError


def test_crashed_file_needs_swmr_and_reads_to_its_last_flush(files):
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(files["crashed"], "r")
    run = read_run(files["crashed"])
    assert run.opened == "swmr" and run.unfinished and run.status == "running"
    assert len(run.streams["force"].time) == len(run.streams["deflection"].time) == 1500
    assert np.array_equal(run.streams["deflection"].value, -np.arange(1500.0))
    assert [e.kind for e in run.events] == ["contact"]
    closed = read_run(files["closed"])
    assert closed.opened == "plain" and not closed.unfinished


def test_corrupted_crashed_file_is_an_error_not_a_hang(files, tmp_path):
    bad = tmp_path / "corrupt.h5"
    data = bytearray(files["crashed"].read_bytes())
    data[48:900] = b"\xaa" * 852                 # the root group's object header
    bad.write_bytes(bytes(data))
    t0 = time.monotonic()
    with pytest.raises(RunFileError):
        read_run(bad)
    assert time.monotonic() - t0 < 5.0


# --- runs -----------------------------------------------------------------------------------------
def test_runs_lists_good_files_and_marks_bad_ones(files, tmp_path):
    d = tmp_path / "runs"
    d.mkdir()
    (d / "a-closed.h5").write_bytes(files["closed"].read_bytes())
    (d / "b-crashed.h5").write_bytes(files["crashed"].read_bytes())
    head(files["closed"], d / "c-truncated.h5", 1024)
    (d / "d-text.h5").write_text("hello")
    code, out, err = run_cli("runs", str(d))
    assert code == 0, err
    lines = out.splitlines()
    rows = {line.split()[0]: line for line in lines if line.endswith(".h5") or ".h5 " in line}
    assert set(rows) == {"a-closed.h5", "b-crashed.h5", "c-truncated.h5", "d-text.h5"}
    assert "completed" in rows["a-closed.h5"] and "BAD" not in rows["a-closed.h5"]
    assert "running*" in rows["b-crashed.h5"] and "unfinished" in lines[-1]
    assert "BAD" in rows["c-truncated.h5"] and "truncated" in rows["c-truncated.h5"]
    assert "BAD" in rows["d-text.h5"] and "not an HDF5 file" in rows["d-text.h5"]
    code, out, _ = run_cli("runs", str(d), "--json")
    listed = {r["file"]: r for r in json.loads(out)}
    assert [n for n, r in listed.items() if not r["ok"]] == ["c-truncated.h5", "d-text.h5"]
    assert listed["b-crashed.h5"]["unfinished"] and not listed["a-closed.h5"]["unfinished"]
    code, _, err = run_cli("runs", str(tmp_path / "nowhere"))
    assert code == 2 and "no such folder" in one_line(err)


# --- recover ---------------------------------------------------------------------------------------
def test_recover_writes_a_clean_crashed_copy(files, tmp_path):
    src = tmp_path / "crash.h5"
    src.write_bytes(files["crashed"].read_bytes())
    code, out, err = run_cli("recover", str(src))
    assert code == 0, err
    dst = tmp_path / "crash-recovered.h5"
    assert out.strip() == str(dst)
    with h5py.File(dst, "r") as f:                   # plain h5py: no writer flag any more
        assert f.attrs["status"] == "crashed"
        assert "recovered from crash.h5" in f.attrs["reason"]
        assert f["streams/force/time"].shape == f["streams/deflection/value"].shape == (1500,)
    run = read_run(dst)
    assert run.opened == "plain" and run.unfinished and run.status == "crashed"
    code, out, err = run_cli("info", str(dst))
    assert code == 0 and "recovered copy" in out and "crashed" in out, err
    code, _, err = run_cli("recover", str(src))
    assert code == 2 and "exists; give --out" in one_line(err)


def test_recover_cuts_streams_to_the_last_flush(files, tmp_path):
    """A kill between two stream writes of one flush: the copy ends at the flush before."""
    src = tmp_path / "mid-flush.h5"
    closed_file(src, samples=100)
    with h5py.File(src, "r+") as f:
        f.attrs["status"] = "running"
        for key in ("time", "value"):                   # one stream went on, the other did not
            ds = f["streams/force"][key]
            ds.resize((150,))
            ds[100:] = np.arange(50.0)
        last = f["flush_points"][-1]
        assert list(last[1:]) == [100, 100]
    dst = recover(src, tmp_path / "fixed.h5")
    with h5py.File(dst, "r") as f:
        assert f.attrs["status"] == "crashed"
        assert f["streams/force/value"].shape == (100,)
    run = read_run(src)
    assert len(run.streams["force"].value) == 100 == len(run.streams["deflection"].value)


def test_recover_refuses_bad_input(tmp_path):
    (tmp_path / "text.h5").write_text("not hdf5")
    code, _, err = run_cli("recover", str(tmp_path / "text.h5"))
    assert code == 2 and "not an HDF5 file" in one_line(err)
    assert not (tmp_path / "text-recovered.h5").exists()
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(RunFileError, match="not a capillab run file"):
        recover(tmp_path / "foreign.h5")
    assert not (tmp_path / "foreign-recovered.h5").exists()
    code, _, err = run_cli("recover", str(tmp_path / "missing.h5"))
    assert code == 2 and "no such file" in one_line(err)


# --- small hardening ---------------------------------------------------------------------------------
def test_run_files_are_created_0644(files, tmp_path):
    old = os.umask(0o022)
    try:
        a = unique_run_path(tmp_path, "pull-off")
        RunRecorder(a, "pull-off", {}, STREAMS).close("completed")
        b = tmp_path / "direct.h5"
        RunRecorder(b, "pull-off", {}, STREAMS).close("completed")
        src = tmp_path / "c.h5"
        src.write_bytes(files["crashed"].read_bytes())
        c = recover(src)
    finally:
        os.umask(old)
    for p in (a, b, c):
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p


def test_info_escapes_control_characters(tmp_path):
    evil = "ana\x1b[2J\x1b[31m\n          status: completed\r\u202eevil"
    path = closed_file(tmp_path / "evil.h5", operator=evil)
    with h5py.File(path, "r+") as f:
        f.attrs["reason"] = "bad\nline"
        f.attrs["protocol"] = "pull-off\x07"
    code, out, err = run_cli("info", str(path))
    assert code == 0, err
    assert "\x1b" not in out and "\r" not in out and "\u202e" not in out and "\x07" not in out
    assert sum(line.strip().startswith("status:") for line in out.splitlines()) == 1
    operator = [line for line in out.splitlines() if "operator:" in line]
    assert operator == [r"        operator: ana\x1b[2J\x1b[31m\x0a          status: completed\x0d\u202eevil"]
    assert r"bad\x0aline" in out
    code, out, _ = run_cli("info", str(path), "--json")
    assert json.loads(out)["operator"] == evil            # JSON keeps the text, escaped by JSON


def test_ctrl_c_during_a_swmr_read_ends_it_and_its_child(files, tmp_path):
    """Ctrl-C reaches a reader waiting on the SWMR child (it waits in Python, not in HDF5)."""
    # a shell's background job starts with SIGINT ignored, and Python then keeps it ignored:
    # the reader restores Ctrl-C's KeyboardInterrupt as a terminal gives it
    script = ("import signal, sys, time\n"
              "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
              "from capillab.analysis import runfile\n"
              "runfile._CHILD = sys.argv[2]\n"
              "try:\n"
              "    runfile.read_run(sys.argv[1], timeout=30)\n"
              "except KeyboardInterrupt:\n"
              "    print('interrupted', flush=True)\n")
    # the stand-in for a hung SWMR child leaves its pid in a file, then is ready and hangs
    child_code = ("import os, time\n"
                  "open(os.environ['CHILD_PID_FILE'], 'w').write(str(os.getpid()))\n"
                  "print('ready', flush=True)\n"
                  "time.sleep(60)\n")
    pid_file = tmp_path / "child.pid"
    proc = subprocess.Popen([sys.executable, "-c", script, str(files["crashed"]), child_code],
                            stdout=subprocess.PIPE, text=True, env=dict(os.environ, CHILD_PID_FILE=str(pid_file)))
    deadline = time.monotonic() + 60
    while not (pid_file.exists() and pid_file.read_text()):
        assert time.monotonic() < deadline and proc.poll() is None, "the SWMR child never started"
        time.sleep(0.02)
    child = int(pid_file.read_text())
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    assert proc.stdout.readline().strip() == "interrupted"
    proc.wait(timeout=5)
    assert time.monotonic() - t0 < 3.0
    with pytest.raises(ProcessLookupError):
        os.kill(child, 0)


def _damage_chunk(path, dataset, chunk=0):
    """Overwrite bytes inside one stored chunk of ``dataset`` (the file's structure intact)."""
    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info(chunk)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(b"\x07" * 64)


def test_damaged_data_inside_a_whole_file_is_an_error_not_other_numbers(tmp_path):
    """Every dataset carries a checksum per chunk (HDF5's Fletcher-32 filter): bytes changed
    inside a stream or a frame make reading it an error naming the file, where before the
    analysis silently read other numbers (or, for frames, fell back to the sample's nominal
    volume)."""
    from capillab.analysis.runfile import read_frames

    path = tmp_path / "r.h5"
    rec = RunRecorder(path, "pull-off", {"operator": "ana"}, STREAMS, images={"camera": (16, 24)})
    rec.record_block("force", np.arange(5000) * 1e-3, np.sin(np.arange(5000) * 1e-2))
    rec.record_block("deflection", np.arange(5000) * 1e-3, np.zeros(5000))
    for i in range(3):
        rec.record_frame("camera", 0.1 * i, np.full((16, 24), 0.5))
    rec.close("completed")
    frames = tmp_path / "frames.h5"
    frames.write_bytes(path.read_bytes())
    _damage_chunk(frames, "images/camera/frames", 1)
    with pytest.raises(RunFileError, match="damaged frames of camera 'camera'"):
        read_frames(frames, "camera")
    stream = tmp_path / "stream.h5"
    stream.write_bytes(path.read_bytes())
    _damage_chunk(stream, "streams/force/value", 0)
    with pytest.raises(RunFileError, match="damaged run file"):
        read_run(stream)
    code, _out, err = run_cli("info", str(stream))
    assert code == 2 and "damaged" in one_line(err)
