"""Reanalysis changes only what the analysis takes: each protocol declares its analysis
settings (``ANALYSIS_SETTINGS``: thresholds, calibration constants, fit options, uncertainty
inputs) and the acquisition settings its analysis reads as recorded (``RECORD_SETTINGS``);
``capillab analyze --set`` of any other setting is refused, one line naming it, exit 2, and
nothing is written. ``capillab protocols NAME`` marks them. The declaration is checked against
what each analysis reads of the settings on its protocol's shared simulated run."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
from clirun import run_cli

from capillab import protocols
from capillab.daq.batch import check_overrides
from capillab.daq.errors import ConfigError
from capillab.protocols.base import Protocol
from capillab.protocols.pull_off import PullOff


@pytest.fixture(scope="module")
def pull_off_file(tmp_path_factory):
    """A pull-off run file written by the recorder, no run: the refusals come before any
    analysis, so a few samples do."""
    from capillab.daq.recorder import RunRecorder

    path = tmp_path_factory.mktemp("refused") / "pull-off.h5"
    settings = {"cycles": 3, "rupture_force": 3e-6, "approach_speed": 2e-4}
    rec = RunRecorder(path, "pull-off", {"settings": settings, "sample": {}}, PullOff.STREAMS)
    t = np.linspace(0.0, 1.0, 50)
    for name in PullOff.STREAMS:
        rec.record_block(name, t, np.zeros_like(t))
    rec.close("completed")
    return path


def _versions(path) -> int:
    with h5py.File(path, "r") as f:
        return len(f["analyses"]) if "analyses" in f else 0


@pytest.mark.parametrize("name", list(protocols.PROTOCOLS))
def test_declared_settings_are_the_protocols_own_and_disjoint(name):
    cls = protocols.load(name)
    assert cls.ANALYSIS_SETTINGS <= set(cls.SETTINGS) and cls.RECORD_SETTINGS <= set(cls.SETTINGS)
    assert not cls.ANALYSIS_SETTINGS & cls.RECORD_SETTINGS


def test_a_declared_setting_the_schema_lacks_is_refused_at_import():
    with pytest.raises(TypeError, match="name no setting: rupture_forse"):
        type("Slip", (Protocol,), {"SETTINGS": {}, "ANALYSIS_SETTINGS": frozenset({"rupture_forse"})})


def test_overrides_are_analysis_settings_only():
    parsed, _ = check_overrides(PullOff, {"rupture_force": "2uN"}, {}, {})
    assert parsed == {"rupture_force": pytest.approx(2e-6)}
    with pytest.raises(ConfigError) as exc:
        check_overrides(PullOff, {"cycles": "2", "max_blind_travel": "x", "bogus": "1"}, {}, {})
    assert exc.value.problems == [
        "settings.cycles: an acquisition setting (how the bench was driven), which a reanalysis cannot change "
        "(pull-off's analysis settings: contact_force, jump_in_force, rupture_force)",
        "settings.max_blind_travel: an acquisition setting (the analysis reads the value recorded), which a "
        "reanalysis cannot change (pull-off's analysis settings: contact_force, jump_in_force, rupture_force)",
        "settings.bogus: unknown setting"]
    harmonic = protocols.load("harmonic")
    with pytest.raises(ConfigError, match=r"settings.cycles: .*\(harmonic's analysis takes no setting\)"):
        check_overrides(harmonic, {"cycles": "2"}, {}, {})


def test_reanalyze_refuses_what_the_analysis_does_not_take():
    """The analysis layer's own guard: never a "changed" for a setting nothing reads."""
    from test_reanalysis_thresholds import _record

    from capillab.analysis.reanalysis import reanalyze

    with pytest.raises(ValueError, match=r"settings.cycles: not an analysis setting of pull-off \(those are: "
                                         r"contact_force, jump_in_force, rupture_force\)"):
        reanalyze(_record(1), PullOff, settings={"cycles": 2})


@pytest.mark.parametrize("setting", ["cycles=2", "approach_speed=1um/s"])
def test_analyze_set_of_an_acquisition_setting_exits_2_and_writes_nothing(pull_off_file, setting):
    before = _versions(pull_off_file)
    code, out, err = run_cli("analyze", str(pull_off_file), "--set", setting, "--write")
    key = setting.split("=")[0]
    assert (code, out) == (2, "")
    assert err.strip().splitlines() == [
        f"capillab: settings.{key}: an acquisition setting (how the bench was driven), which a reanalysis "
        "cannot change (pull-off's analysis settings: contact_force, jump_in_force, rupture_force)"]
    assert _versions(pull_off_file) == before


def test_protocols_listing_marks_the_analysis_and_recorded_settings():
    code, out, _ = run_cli("protocols", "pull-off")
    assert code == 0
    marks = {line.split()[1]: line.split()[0] for line in out.splitlines() if line[:3] in ("  A", "  R")}
    assert marks == {"contact_force": "A", "jump_in_force": "A", "rupture_force": "A", "max_blind_travel": "R"}
    assert "`capillab analyze RUN --set` may change it" in out
    assert "\n    cycles " in out          # an acquisition setting: unmarked


@pytest.mark.slow
@pytest.mark.parametrize("name", list(protocols.PROTOCOLS))
def test_what_each_analysis_reads_is_declared(tmp_path_factory, name):
    """The settings each protocol's analysis read on its shared run (tests/shared_runs.py, the
    every-protocol file checks' runs: made once per session, their reads noted as the session
    analysed them) are among its declared analysis or recorded settings: a new read of an
    undeclared one fails here."""
    from shared_runs import shared_run
    from short_runs import every_protocol

    seed, settings = every_protocol().get(name, (1, {}))
    run = shared_run(tmp_path_factory, name, seed, settings)
    assert run.status == "completed" and run.analysis_error is None, (run.reason, run.analysis_error)
    cls = protocols.load(name)
    read = set(run.settings_read or ())
    undeclared = read - cls.ANALYSIS_SETTINGS - cls.RECORD_SETTINGS
    assert not undeclared, f"{name}'s analysis reads {sorted(undeclared)}: declare them"
    assert read <= set(cls.SETTINGS), sorted(read - set(cls.SETTINGS))


def test_a_stored_version_with_an_acquisition_setting_is_replayed_without_it(pull_off_file, capsys):
    """A version written before the declaration (``--set cycles=1 --write`` stored it, and its
    results were the recorded cycles'): ``--version N`` replays the analysis settings alone."""
    from capillab.daq.runfile_cli import _analysis_part

    kept = _analysis_part(pull_off_file, {"cycles": 1, "rupture_force": 2e-6}, 3)
    assert kept == {"rupture_force": 2e-6}
    assert capsys.readouterr().err.strip() == (
        f"{pull_off_file}: analysis version 3's settings.cycles is an acquisition setting, which its "
        "analysis never took: replayed without it")
