"""A pull-off run whose process died after a finished cycle keeps that cycle's force std and
frame volume: the instruments' identities (the beam stiffness and its std, the camera's pixel
size) are written as the run file opens, with everything else the analysis reads besides the
streams, events and frames. A file from before that, without identities, takes the bench file's
figures and says so; what neither holds is assumed and flagged, never left out of the std.

A crashed file is made cheaply: a copy of the session's shared one-cycle run (tests/shared_runs.py)
keeping only the root attributes a run file holds before its first sample, as seen on a fresh
run stopped there, and the datasets written while it runs (docs/run-file.md)."""
import re
import shutil

import h5py
import pytest
from shared_runs import scores_module, shared_run

from capillab.analysis import pulloff
from capillab.analysis.runfile import read_run

WRITTEN_WHILE_RUNNING = {"streams", "events", "flush_points", "images"}


class _Opened(Exception):
    """Stops a session once its run file is open, before the protocol runs."""


@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    """(run file, its analysis) of the shared one-cycle pull-off, seed 1."""
    run = shared_run(tmp_path_factory, "pull-off", 1, dict(scores_module().LIGHT["pull-off"]))
    assert run.status == "completed", run.reason
    return run.run_file, pulloff.analyze_run(read_run(run.run_file))


@pytest.fixture(scope="module")
def opened_attrs(tmp_path_factory) -> set[str]:
    """The root attributes of a pull-off run file as the session opened it (stopped as its run
    context is made: the instruments connected, no sample taken)."""
    from capillab.daq.session import RunRequest, run_session

    seen: set[str] = set()

    def stop(ctx):
        seen.update(ctx.recorder._file.attrs)        # the writer's own open file
        raise _Opened

    with pytest.raises(_Opened):
        run_session(RunRequest(protocol="pull-off", sim=True, seed=1, assume_yes=True, analyze=False,
                               out_dir=str(tmp_path_factory.mktemp("opened"))), on_context=stop)
    return seen


def _crashed(src, dst, keep: set[str], bench=None):
    """A copy of ``src`` holding what a file whose writer died holds: the root attributes in
    ``keep`` (status ``running``), the datasets written while running; ``bench`` edits its
    bench_config text."""
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        for key in set(f.attrs) - keep:
            del f.attrs[key]
        for name in set(f) - WRITTEN_WHILE_RUNNING:
            del f[name]
        f.attrs["status"] = "running"
        if bench is not None:
            f.attrs["bench_config"] = bench(f.attrs["bench_config"])
    run = read_run(dst)
    assert run.unfinished
    return pulloff.analyze_run(run)


def _same_cycle(got: dict, want: dict) -> None:
    assert got["cycles"] == want["cycles"] == 1
    assert got["pull_off_force"] == want["pull_off_force"]
    assert got["pull_off_force_cycle_std"] == pytest.approx(want["pull_off_force_cycle_std"], rel=1e-12)
    assert got["volume"] == pytest.approx(want["volume"], rel=1e-12)


def test_a_file_whose_writer_died_keeps_the_force_std_and_frame_volume(complete, opened_attrs, tmp_path):
    path, full = complete
    assert "instruments" in opened_attrs           # identities queried as the instruments opened
    got = _crashed(path, tmp_path / "crashed.h5", opened_attrs)
    _same_cycle(got, full)
    names = [c["name"] for c in got["pull_off_force_budget"][0]]
    assert "beam stiffness" in names
    stiff = next(c for c in got["pull_off_force_budget"][0] if c["name"] == "beam stiffness")
    # the simulated beam's drawing tolerance, 3 %: half of this run's variance
    assert stiff["contribution"] == pytest.approx(0.03 * got["pull_off_force"][0], rel=1e-9)
    assert stiff["percent"] > 25
    assert got["model_inputs"] == "camera"
    assert "instrument_flags" not in got and "input_flags" not in got


def test_an_older_file_without_identities_takes_the_bench_files_and_says_so(complete, opened_attrs, tmp_path):
    path, full = complete
    got = _crashed(path, tmp_path / "old.h5", opened_attrs - {"instruments"})
    _same_cycle(got, full)
    assert any("beam stiffness and its std are the bench file's" in f for f in got["instrument_flags"])
    assert any("pixel size is its bench file's" in f for f in got["input_flags"])


def test_a_stiffness_from_a_calibration_file_not_recorded_is_assumed_and_flagged(complete, opened_attrs, tmp_path):
    path, full = complete

    def calibrated(text):
        return re.sub(r"(?m)^stiffness = .*$", 'calibration_file = "beam-calibration.toml"', text)

    got = _crashed(path, tmp_path / "calibrated.h5", opened_attrs - {"instruments"}, calibrated)
    stiff = next(c for c in got["pull_off_force_budget"][0] if c["name"] == "beam stiffness")
    # k as the driver used it, from force / deflection; its std the assumed 5 %, not none
    assert stiff["value"] == pytest.approx(5.0, rel=1e-6)
    assert stiff["contribution"] == pytest.approx(0.05 * got["pull_off_force"][0], rel=1e-9)
    assert got["pull_off_force_cycle_std"][0] > full["pull_off_force_cycle_std"][0]
    assert any("std is unknown, 5 % assumed" in f and "beam-calibration.toml" in f for f in got["instrument_flags"])


def test_frames_without_a_pixel_size_take_the_nominal_volume_and_say_so(complete, opened_attrs, tmp_path):
    path, full = complete

    def no_scale(text):
        return re.sub(r"(?m)^pixel_size = .*\n", "", text)

    got = _crashed(path, tmp_path / "no-scale.h5", opened_attrs - {"instruments"}, no_scale)
    sample = read_run(path).meta("sample")
    assert got["volume"] == [sample["volume"]] != full["volume"]
    assert any(f.startswith("cycle 1: no pixel size for its frames: its volume is the sample's nominal")
               for f in got["input_flags"])
    assert any("the camera has no pixel size (the run file holds no instrument identities" in f
               for f in got["input_flags"])


def test_analyze_says_which_figures_are_not_the_runs_own(complete, opened_attrs, tmp_path):
    from clirun import run_cli

    from capillab.daq.batch import NO_IDENTITIES, analyse_path

    path, _full = complete
    _crashed(path, tmp_path / "old.h5", opened_attrs - {"instruments"})
    code, out, err = run_cli("analyze", str(tmp_path / "old.h5"))
    assert code == 0, err
    assert "flag: the run file holds no instrument identities" in out and "beam stiffness" in out

    # a force instrument the pull-off analysis takes no figure of from the bench file: the
    # missing identities are said for it
    def sensor(text):
        return text.replace('driver = "cantilever"', 'driver = "femtotools-ft-s270"')

    _crashed(path, tmp_path / "sensor.h5", opened_attrs - {"instruments"}, sensor)
    row = analyse_path(str(tmp_path / "sensor.h5"))
    assert row["ok"], row["error"]
    assert row["result"]["instrument_flags"] == [NO_IDENTITIES]
    assert "beam stiffness" not in [c["name"] for c in row["result"]["pull_off_force_budget"][0]]
