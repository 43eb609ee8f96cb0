"""Disks: ``--out`` checked before anything opens (a folder, writable, room for the run), and a
disk that fills mid-run stops the run (exit 1), keeps what was flushed and closes the file
``failed`` with the reason, or leaves it for ``capillab recover``: never a traceback."""
import errno

import h5py
import pytest
from clirun import run_cli

from capillab.daq import disk, recorder
from capillab.daq.cli import main


def problem_lines(stderr):
    assert "Traceback" not in stderr
    return [line for line in stderr.splitlines()
            if line.strip() and "starting the simulated" not in line]


def test_out_an_existing_file_exits_2_before_anything_opens(tmp_path):
    existing = tmp_path / "runs"
    existing.write_text("not a folder")
    code, _, err = run_cli("run", "pull-off", "--sim", "--out", str(existing))
    assert code == 2
    assert problem_lines(err) == [f"capillab: --out {existing}: is an existing file, not a folder for run files"]


def test_check_a_misspelt_simulated_bench_exits_2_with_the_names():
    code, _, err = run_cli("check", "--sim", "pul-off")
    assert code == 2
    (line,) = problem_lines(err)
    assert "--sim: unknown simulated bench 'pul-off' (did you mean 'pull-off'?" in line
    assert "'capillab sim list' lists them" in line


def test_out_read_only_exits_2(tmp_path, monkeypatch, capsys):
    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(disk.tempfile, "TemporaryFile", read_only)
    assert main(["run", "pull-off", "--sim", "--out", str(tmp_path / "runs")]) == 2
    assert problem_lines(capsys.readouterr().err) == [
        f"capillab: --out {tmp_path / 'runs'}: not writable (Read-only file system)"]
    assert not (tmp_path / "runs").exists()


def test_out_without_room_for_the_run_exits_2(tmp_path, monkeypatch, capsys):
    usage = disk.shutil.disk_usage(tmp_path)
    monkeypatch.setattr(disk.shutil, "disk_usage", lambda p: usage._replace(free=3_000_000))
    # the pull-off run with its camera frames is about 6.5 MB
    assert main(["run", "pull-off", "--sim", "--out", str(tmp_path / "runs")]) == 2
    (line,) = problem_lines(capsys.readouterr().err)
    assert line.startswith(f"capillab: --out {tmp_path / 'runs'}: 3 MB free, the run needs about 6.5")


def test_out_without_room_even_to_open_a_run_file_says_so(tmp_path, monkeypatch, capsys):
    """The first check comes before the plan's size is known: its line says what it needs."""
    usage = disk.shutil.disk_usage(tmp_path)
    monkeypatch.setattr(disk.shutil, "disk_usage", lambda p: usage._replace(free=200_000))
    assert main(["run", "pull-off", "--sim", "--out", str(tmp_path / "runs")]) == 2
    assert problem_lines(capsys.readouterr().err) == [
        f"capillab: --out {tmp_path / 'runs'}: 0.2 MB free, less than the 1.05 MB any run file "
        "needs to open and close"]


def test_the_estimate_follows_the_plan():
    from capillab import protocols

    cls = protocols.load("pull-off")
    s = {k: v.default for k, v in cls.SETTINGS.items()} | {"approach_start": 5.45e-3, "approach_limit": 4.7e-3}
    bench = {"roles": {"camera": "cam"}, "instruments": {"cam": {"frame_size": [480, 640]}}}
    with_camera = disk.estimate_run_bytes(cls(s), s, bench)
    without = disk.estimate_run_bytes(cls(s), s, {})
    assert with_camera - without == pytest.approx(10 * 480 * 640 * 2, abs=2)   # 1 reference + 3 x (contact + 2)
    longer = disk.estimate_run_bytes(cls(s | {"cycles": 30}), s, {})
    assert longer - disk.OVERHEAD == pytest.approx(10 * (without - disk.OVERHEAD), abs=10)


def _run_until_full(tmp_path, capsys):
    code = main(["run", "pull-off", "--sim", "--set", "cycles=1", "--set", "frames_per_retract=0",
                 "--out", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (path,) = (tmp_path / "runs").glob("*.h5")
    return code, err, path


def test_disk_filling_mid_run_stops_it_and_closes_the_file_failed(tmp_path, monkeypatch, capsys):
    calls = {"n": 0}

    def free(path):          # room for the first writes, then the disk is full
        calls["n"] += 1
        return 10**9 if calls["n"] < 12 else 100_000

    monkeypatch.setattr(disk, "free_bytes", free)
    code, err, path = _run_until_full(tmp_path, capsys)
    assert code == 1
    assert "run failed: run file" in err and "disk full" in err
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "failed"
        assert "disk full" in f.attrs["reason"]
        assert f["streams/force/time"].shape[0] > 0            # what was flushed is kept
        kinds = [k.decode() for k in f["events"]["kind"]]
        assert "fault" in kinds and "stop" in kinds            # the stops, after the fault
    assert not list((tmp_path / "runs").glob(".*.reserve"))


def test_enospc_inside_hdf5_leaves_a_file_recover_closes(tmp_path, monkeypatch, capsys):
    real, calls = recorder._append, {"n": 0}

    def append(ds, n, arr):
        calls["n"] += 1
        if calls["n"] > 12:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(ds, n, arr)

    monkeypatch.setattr(recorder, "_append", append)
    code, err, path = _run_until_full(tmp_path, capsys)
    assert code == 1
    assert "capillab recover" in err
    monkeypatch.setattr(recorder, "_append", real)
    assert main(["recover", str(path)]) == 0
    recovered = capsys.readouterr().out.strip().splitlines()[-1]
    with h5py.File(recovered, "r") as f:
        assert f.attrs["status"] == "crashed"
        assert f["streams/force/time"].shape[0] > 0


@pytest.mark.parametrize("exc, full", [(OSError(errno.ENOSPC, "x"), True),
                                      (RuntimeError("Unable to flush (No space left on device)"), True),
                                      (OSError(errno.EIO, "x"), False)])
def test_enospc_is_told_from_other_errors(exc, full):
    assert disk.is_enospc(exc) is full
