"""Run files that strict NeXus tools accept (issue 28): nexusformat's validator reports no
error, /entry carries start/end time, NXsample, NXinstrument, the run's uid, no private
definition, ``*_errors`` beside values with a std; files of format 1.1 still read and are
brought up to date by ``analyze --write``, their recorded analysis kept as v000."""
import json
import logging
import uuid

import h5py
import numpy as np
import pytest
from test_pulloff_detect import synthetic

from capillab.analysis.runfile import read_run
from capillab.analysis.versions import list_versions
from capillab.daq.recorder import RunRecorder

SAMPLE = {"gripper": "sphere", "gripper_radius": 0.5e-3, "liquid": "water", "volume": 0.05e-9,
          "theta_gripper_deg": 30.0, "theta_component_deg": 30.0}
BENCH = '[instruments.stage]\ndriver = "pi-gcs2"\nurl = "tcp://127.0.0.1:50000"\n[roles]\nstage = "stage"\n'


def nexus_check(path) -> tuple[int, int, list[str]]:
    """(warnings, errors, error lines) of nexusformat's validator on the whole file."""
    pytest.importorskip("nexusformat")
    from nexusformat.nexus.validate import validate_file

    logger = logging.getLogger("NXValidate")
    lines: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record):
            if record.levelno >= logging.ERROR:
                lines.append(record.getMessage())

    h = Keep()
    logger.addHandler(h)
    old, prop = logger.level, logger.propagate
    logger.setLevel(logging.WARNING)
    logger.propagate = False
    try:
        warnings, errors = validate_file(str(path))
    finally:
        logger.removeHandler(h)
        logger.setLevel(old)
        logger.propagate = prop
    return warnings, errors, [x.strip() for x in lines]


def pynx_check(path) -> tuple[bool, list[str], list[str]]:
    """(valid, errors, warnings) of pynxtools' validation of ``/entry`` against the NeXus base
    classes it uses (no application definition: NXroot), as ``pynx validate
    --ignore-undocumented`` does: capillab's own fields in NXsample, NXcollection and
    NXparameters are not in the base classes and would each be a warning otherwise."""
    pytest.importorskip("pynxtools")
    from pynxtools.dataconverter.validation import validate_hdf_group_against

    logger = logging.getLogger("pynxtools")
    seen: list[tuple[int, str]] = []

    class Keep(logging.Handler):
        def emit(self, record):
            seen.append((record.levelno, record.getMessage()))

    h = Keep()
    logger.addHandler(h)
    old, prop = logger.level, logger.propagate
    logger.setLevel(logging.INFO)
    logger.propagate = False
    # pynxtools' own handler prints every finding: kept quiet while we collect them
    quiet = [x for x in logger.handlers if x is not h]
    for x in quiet:
        logger.removeHandler(x)
    try:
        with h5py.File(path, "r") as f:
            valid = validate_hdf_group_against("NXroot", f["entry"], str(path), True)
    finally:
        logger.removeHandler(h)
        for x in quiet:
            logger.addHandler(x)
        logger.setLevel(old)
        logger.propagate = prop
    errors = [m for lv, m in seen if lv >= logging.ERROR]
    warnings = [m for lv, m in seen if logging.WARNING <= lv < logging.ERROR]
    return bool(valid), errors, warnings


def make_run(path, results=True):
    from capillab.analysis.reanalysis import reanalyze
    from capillab.daq.output import clean
    from capillab.protocols.pull_off import PullOff

    t, f, z, _ = synthetic(cycles=2)
    settings = {"jump_in_force": 10e-6, "contact_force": 20e-6, "rupture_force": 3e-6}
    rec = RunRecorder(path, "pull-off", {"sample": SAMPLE, "settings": settings, "operator": "ana",
                                         "bench_config": BENCH, "liquid": {"name": "water", "surface_tension": 0.0728},
                                         "settings_units": {k: "N" for k in settings}},
                      {"force": "N", "deflection": "m", "stage_position": "m"})
    rec.record_block("force", t, f)
    rec.record_block("deflection", t, np.zeros_like(t))
    rec.record_block("stage_position", t, z)
    rec.event("contact", 1.0, 0, value=-2e-5, units="N")
    rec.close("completed", results=None,
              end_metadata={"instruments": {"stage": {"idn": "(c)2015 Physik Instrumente C-863",
                                                      "model": "C-863"}}})
    if results:
        from capillab.analysis.versions import write_version
        from capillab.daq.nexus import write_default_plot
        from capillab.daq.recorder import write_results

        result = clean(reanalyze(read_run(path), PullOff)[0])
        write_version(path, result, {}, {}, number=0)
        with h5py.File(path, "r+") as fh:
            write_results(fh, result)
            write_default_plot(fh, "pull-off", result)
    return path


@pytest.fixture
def run_file(tmp_path):
    return make_run(tmp_path / "p.h5")


def test_a_run_file_validates_with_no_error(run_file):
    warnings, errors, lines = nexus_check(run_file)
    assert errors == 0, lines
    with h5py.File(run_file, "r") as f:
        assert f.attrs["NX_class"] == "NXroot" and f.attrs["default"] == "entry"
        assert f.attrs["format_version"] == "1.2"
        assert "NX_class" not in f["streams"].attrs and "NX_class" not in f["results"].attrs
        e = f["entry"]
        assert e.attrs["NX_class"] == "NXentry" and "definition" not in e
        assert e["start_time"][()].decode().startswith(f.attrs["start_time"][:19])
        assert e["end_time"][()] and e["duration"].attrs["units"] == "s"
        assert uuid.UUID(e["entry_identifier_uuid"][()].decode()) == uuid.UUID(f.attrs["uid"])
        s = e["sample"]
        assert s.attrs["NX_class"] == "NXsample"
        assert s["gripper_radius"][()] == 0.5e-3 and s["gripper_radius"].attrs["units"] == "m"
        assert s["volume"].attrs["units"] == "m^3" and s["theta_gripper_deg"].attrs["units"] == "degree"
        assert s["liquid_properties/surface_tension"][()] > 0.07
        i = e["instrument"]
        assert i.attrs["NX_class"] == "NXinstrument"
        assert i["stage"].attrs["NX_class"] == "NXcollection"
        assert i["stage/model"][()] == b"C-863" and i["stage/driver"][()] == b"pi-gcs2"
        assert e["parameters"].attrs["NX_class"] == "NXparameters"
        assert e["parameters/contact_force"].attrs["units"] == "N"
        assert e["user/name"][()] == b"ana"
        assert e["program_name"].attrs["version"]
        # every value with a per-item std has its *_errors beside it
        r = e["results"]
        assert r["volume_errors"][...] == pytest.approx(f["results/volume_std"][...])
        assert r["pull_off_force"].attrs["units"] == "N"
        assert e["streams/force"].attrs["NX_class"] == "NXdata"
        assert e["analysis_v000"].attrs["NX_class"] == "NXprocess"
        assert e["analysis_v000/sequence_index"][()] == 1          # NXprocess counts from 1
        assert e["main"].attrs["signal"] == "force"


def test_silx_finds_the_default_plot(run_file):
    silx_nxdata = pytest.importorskip("silx.io.nxdata")
    with h5py.File(run_file, "r") as f:
        nx = silx_nxdata.get_default(f)
        assert nx is not None and nx.is_valid
        assert nx.signal_name == "force (N)" and nx.axes_names == ["stage_position (m)"]
        assert nx.signal.shape == f["streams/force/value"].shape


def test_a_declared_results_plot_has_error_bars(tmp_path):
    """A protocol's VIEWS.nexus_plot of results keys: the signal, its axis and <signal>_errors."""
    from capillab.daq.nexus import write_default_plot

    path = tmp_path / "afm.h5"
    rec = RunRecorder(path, "afm-pull-off", {}, {"deflection": "m"})
    rec.record_block("deflection", np.arange(5.0), np.zeros(5))
    rec.close("completed")
    results = {"humidity": [0.2, 0.4, 0.6], "pull_off_force": [1e-7, 1.2e-7, 1.5e-7],
               "pull_off_force_std": [1e-9, 2e-9, 3e-9],
               "units": {"humidity": "1", "pull_off_force": "N", "pull_off_force_std": "N"}}
    with h5py.File(path, "r+") as f:
        write_default_plot(f, "afm-pull-off", results)
    with h5py.File(path, "r") as f:
        d = f["entry/main"]
        assert d.attrs["signal"] == "pull_off_force" and list(d.attrs["axes"]) == ["humidity"]
        assert d["pull_off_force_errors"][...] == pytest.approx([1e-9, 2e-9, 3e-9])
        assert d["pull_off_force"].attrs["units"] == "N"
    assert nexus_check(path)[1] == 0
    silx_nxdata = pytest.importorskip("silx.io.nxdata")
    with h5py.File(path, "r") as f:
        nx = silx_nxdata.get_default(f)
        assert nx.is_valid and nx.errors is not None


def _as_format_1_1(path):
    """What a format 1.1 writer left: no uid, software, sample units or versions, /streams and
    /results marked NXcollection, a private definition."""
    with h5py.File(path, "r+") as f:
        for key in ("uid", "software", "sample_units", "settings_units"):
            if key in f.attrs:
                del f.attrs[key]
        f.attrs["format_version"] = "1.1"
        f["streams"].attrs["NX_class"] = "NXcollection"
        f["results"].attrs["NX_class"] = "NXcollection"
        del f["analyses"]
        del f["entry"]
        e = f.create_group("entry")
        e.attrs["NX_class"] = "NXentry"
        e["definition"] = "capillab-run"


def test_format_1_1_files_read_and_are_brought_up_to_date(run_file, capsys):
    from capillab.daq.cli import main

    _as_format_1_1(run_file)
    assert nexus_check(run_file)[1] == 2          # the two NXcollection under NXroot
    run = read_run(run_file)
    recorded = run.results
    assert run.uid == read_run(run_file).uid      # stable name-based id for old files
    assert uuid.UUID(run.uid).version == 5
    assert run.sample_units()["volume"] == "m^3"
    # listed as version 0 before any write
    assert [v["version"] for v in list_versions(run_file)] == [0]
    assert main(["analyze", str(run_file), "--sample", "theta_gripper_deg=20", "--write", "--json"]) == 0
    capsys.readouterr()
    versions = list_versions(run_file)
    assert [v["version"] for v in versions] == [0, 1]
    assert versions[0]["results"] == recorded          # the run's own analysis is kept
    assert versions[1]["changed"] == {"sample.theta_gripper_deg": [30.0, 20.0]}
    assert "git_commit" in versions[1]["software"] or versions[1]["software"]["capillab"]
    assert nexus_check(run_file)[1] == 0


def test_streams_survive_write_bit_for_bit(run_file, capsys):
    from capillab.daq.cli import main

    with h5py.File(run_file, "r") as f:
        before = {n: (g["time"][...].tobytes(), g["value"][...].tobytes()) for n, g in f["streams"].items()}
        events = f["events"][...].tobytes()
    assert main(["analyze", str(run_file), "--write", "--json"]) == 0
    capsys.readouterr()
    with h5py.File(run_file, "r") as f:
        after = {n: (g["time"][...].tobytes(), g["value"][...].tobytes()) for n, g in f["streams"].items()}
        assert after == before and f["events"][...].tobytes() == events
        assert json.loads(f.attrs["software"])["packages"]["numpy"] == np.__version__
