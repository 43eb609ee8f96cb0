"""The analyst's side on a synthetic pull-off run file: re-detection with new thresholds,
analysis versions, tables, export and the report."""
import json

import numpy as np
import pytest
from clirun import run_cli
from test_pulloff_detect import synthetic

from capillab.analysis import tables
from capillab.analysis.reanalysis import reanalyze
from capillab.analysis.runfile import read_run
from capillab.analysis.versions import list_versions, write_version
from capillab.daq.recorder import RunRecorder
from capillab.protocols.pull_off import PullOff

SAMPLE = {"gripper": "sphere", "gripper_radius": 0.5e-3, "liquid": "water", "volume": 0.05e-9,
          "theta_gripper_deg": 30.0, "theta_component_deg": 30.0}


@pytest.fixture
def run_file(tmp_path):
    t, f, z, _ = synthetic(cycles=2)
    settings = {"jump_in_force": 10e-6, "contact_force": 20e-6, "rupture_force": 3e-6}
    rec = RunRecorder(tmp_path / "p.h5", "pull-off", {"sample": SAMPLE, "settings": settings},
                      {"force": "N", "deflection": "m", "stage_position": "m"})
    rec.record_block("force", t, f)
    rec.record_block("deflection", t, np.zeros_like(t))
    rec.record_block("stage_position", t, z)
    rec.close("completed")
    return tmp_path / "p.h5"


def test_reanalysis_redetects_phases_and_uses_new_sample_values(run_file):
    run = read_run(run_file)
    assert not run.events                       # the file has no phase events at all
    result, changed = reanalyze(run, PullOff)
    assert result["cycles"] == 2
    assert result["pull_off_force"] == pytest.approx([100e-6, 100e-6], rel=1e-3)
    # separation from where the stage dwelt (5 um into the rigid contact): 120 + 5 um
    assert result["rupture_distance"] == pytest.approx([125e-6, 125e-6], abs=1e-6)
    assert changed == {}
    other, changed = reanalyze(run, PullOff, sample={"theta_gripper_deg": 20.0})
    assert changed == {"sample.theta_gripper_deg": [30.0, 20.0]}
    assert other["model_pull_off_force"] > result["model_pull_off_force"]   # smaller angle pulls harder


def test_versions_are_appended_and_listed(run_file):
    run = read_run(run_file)
    r1, c1 = reanalyze(run, PullOff)
    r2, c2 = reanalyze(run, PullOff, sample={"theta_gripper_deg": 20.0})
    assert write_version(run_file, r1, {}, c1) == 1
    assert write_version(run_file, r2, {"sample": {"theta_gripper_deg": 20.0}}, c2) == 2
    versions = list_versions(run_file)
    assert [v["version"] for v in versions] == [1, 2]
    assert versions[1]["changed"] == {"sample.theta_gripper_deg": [30.0, 20.0]}
    assert versions[1]["results"]["model_pull_off_force"] == pytest.approx(r2["model_pull_off_force"])
    import h5py

    with h5py.File(run_file, "r") as f:
        assert f["analyses/v002/model_pull_off_force"].attrs["units"] == "N"
        assert f["streams/force/value"].shape[0] > 0          # raw data untouched


def test_tables_keep_time_bases_unless_asked(run_file):
    run = read_run(run_file)
    ds = tables.to_xarray(run)
    assert set(ds.data_vars) == {"force", "deflection", "stage_position"}
    assert ds["force"].attrs["units"] == "N" and "time_force" in ds["force"].dims
    common = tables.to_xarray(run, resample="linear")
    assert common.attrs["resampling"].startswith("linear")
    df = tables.to_dataframe(run, resample="nearest")
    assert "force (N)" in df.columns and df.index.name == "time (s)"
    long = tables.to_dataframe(run)
    assert set(long.columns) == {"stream", "time", "value", "units"}
    with pytest.raises(ValueError, match="resample must be one of"):
        tables.to_xarray(run, resample="cubic")


def test_export_and_report(run_file, tmp_path):
    import pandas as pd

    from capillab.daq.report import write_report

    run = read_run(run_file)
    files = tables.export(run, tmp_path / "exp", "csv")
    force = pd.read_csv([p for p in files if p.name.endswith(".force.csv")][0])
    assert list(force.columns) == ["time (s)", "force (N)"] and len(force) == len(run.streams["force"].time)
    meta = json.loads([p for p in files if p.name.endswith(".metadata.json")][0].read_text())
    assert meta["streams"]["force"]["units"] == "N"
    nc = tables.export(run, tmp_path / "nc", "netcdf")
    assert nc[0].suffix == ".nc" and nc[0].stat().st_size > 1000
    page = write_report(run_file, tmp_path / "rep")
    text = page.read_text()
    assert "data:image/png;base64," in text and "Results" in text
    assert (tmp_path / "rep" / "p.streams.svg").exists()


def test_analyze_cli_versions_and_batch(run_file, tmp_path):
    code, out, err = run_cli("analyze", str(run_file), "--sample", "theta_gripper_deg=20", "--write", "--json")
    assert code == 0, err
    first = json.loads(out)
    code, out, err = run_cli("analyze", str(run_file), "--write", "--json")
    assert code == 0, err
    second = json.loads(out)
    assert first["model_pull_off_force"] > second["model_pull_off_force"]
    code, out, err = run_cli("info", str(run_file), "--json")
    assert code == 0, err
    info = json.loads(out)
    assert [a["version"] for a in info["analyses"]] == [1, 2]
    assert set(info["analyses"][0]) >= {"version", "created", "parameters", "results"}
    # bad overrides: one line each, exit 2, nothing written
    code, out, err = run_cli("analyze", str(run_file), "--sample", "theta_gripper_deg=200", "--set",
                             "contact_forse=1")
    assert code == 2 and out == ""
    assert "sample.theta_gripper_deg" in err and "settings.contact_forse: unknown setting" in err
    # a folder with a good copy and a damaged file, on two dask workers
    import shutil

    folder = tmp_path / "batch"
    folder.mkdir()
    shutil.copy(run_file, folder / "a.h5")
    (folder / "b.h5").write_bytes(run_file.read_bytes()[:1000])
    # the workers are processes of dask's own (the point of --jobs); the command runs here, and
    # the logger levels and dask configuration it sets are put back after it (tests/clirun.py)
    code, out, err = run_cli("analyze", str(folder), "--jobs", "2", "--json")
    assert code == 1, err          # one bad file
    rows = json.loads(out)
    assert [r["file"] for r in rows] == ["a.h5", "b.h5"]
    assert rows[0]["ok"] and rows[0]["cycles"] == 2
    assert not rows[1]["ok"] and "truncated" in rows[1]["error"]


def test_nexus_default_plot_opens_in_silx(run_file):
    """NeXus @default chain (NXroot -> NXentry -> NXdata) as silx resolves it."""
    silx_nxdata = pytest.importorskip("silx.io.nxdata")
    import h5py

    from capillab.daq.nexus import write_default_plot

    result, _ = reanalyze(read_run(run_file), PullOff)
    with h5py.File(run_file, "r+") as f:
        write_default_plot(f, "pull-off", result)
    with h5py.File(run_file, "r") as f:
        nx = silx_nxdata.get_default(f)
        assert nx is not None and nx.is_valid
        assert nx.signal_name == "force (N)" and nx.axes_names == ["stage_position (m)"]
        assert nx.signal.shape == nx.axes[0].shape == f["streams/force/value"].shape
        assert silx_nxdata.is_valid_nxdata(f["streams/force"])


@pytest.mark.parametrize("command", [["report"], ["report", "--format", "pdf"], ["export"],
                                     ["export", "--format", "netcdf"]])
def test_out_that_is_a_file_is_refused_naming_it(run_file, tmp_path, capsys, command):
    """--out naming an existing file: one line naming --out, exit 2, before any work (it was
    'FileExistsError: [Errno 17]', exit 1)."""
    from capillab.daq.cli import main

    afile = tmp_path / "afile"
    afile.write_text("")
    assert main([command[0], str(run_file), *command[1:], "--out", str(afile)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "existing file" in err[0]


def test_the_report_and_exports_name_the_analysis_version_and_what_it_used(run_file, tmp_path):
    """After `analyze --sample theta_gripper_deg=20 --write`, the report's results are that
    version's: its Run table names the version and the change, its Sample table shows the value
    the results used beside the recorded one (it showed 30 beside results made with 20), and
    every export's metadata carries the version."""
    from capillab.daq.cli import main
    from capillab.daq.report import report_tables

    assert main(["analyze", str(run_file), "--sample", "theta_gripper_deg=20", "--write"]) == 0
    run = read_run(run_file)
    tables_by_title = {title: rows for title, _head, rows in report_tables(run, run.results)}
    analysis = dict(tables_by_title["Run"])["analysis"]
    assert analysis.startswith("version 1 of ") and "sample.theta_gripper_deg 30.0 -> 20" in analysis
    assert dict(tables_by_title["Sample"])["theta_gripper_deg"].startswith("20")
    assert "(recorded 30" in dict(tables_by_title["Sample"])["theta_gripper_deg"]
    meta = tables.run_metadata(run)
    assert meta["analysis_version"] == 1 and meta["analysis_changed"]["sample.theta_gripper_deg"][1] == 20
