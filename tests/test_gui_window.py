"""The live window under pytest-qt, headless (QT_QPA_PLATFORM=offscreen, set before Qt is
imported). The run tests drive a short simulated pull-off from the buttons."""
from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("QT_LOGGING_RULES", "qt.qpa.*=false")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")

from capillab.analysis.runfile import read_run  # noqa: E402

# a short pull-off on the simulated bench: one cycle, quick moves (about 10 s)
FAST = {"cycles": "1", "dwell": "0.1", "approach_speed": "400 um/s", "retract_speed": "300 um/s",
        "travel_speed": "3 mm/s", "retract_distance": "450 um"}


def _window(qtbot, **kw):
    from capillab.daq.gui.window import MainWindow

    kw.setdefault("refresh_hz", 10)     # the tests check that data flows, not how fast
    win = MainWindow(**kw)
    qtbot.addWidget(win)
    win.show()
    return win


def test_invalid_value_shows_inline_and_start_stays_disabled(qtbot, tmp_path):
    from PySide6 import QtCore

    win = _window(qtbot, protocol="pull-off", sim=True, out_dir=str(tmp_path))
    assert win.start_button.isEnabled()
    speed = win.form.editors["approach_speed"]
    error = win.form.errors["approach_speed"]
    for bad in ("fast", "20 N", "1e-3 m"):         # not a number, wrong unit, m for m/s
        speed.setText(bad)
        assert error.isVisible() and "approach_speed" in error.text(), bad
        assert not win.start_button.isEnabled()
    win.form.editors["cycles"].setText("2.5")
    assert win.form.errors["cycles"].isVisible()
    speed.setText("150 um/s")
    assert not error.isVisible()
    assert not win.start_button.isEnabled()        # cycles is still wrong
    win.form.editors["cycles"].setText("2")
    assert win.start_button.isEnabled()
    assert win.form.overrides() == {"approach_speed": "150 um/s", "cycles": "2"}
    win.form.editors["cycles"].setText("x")
    qtbot.mouseClick(win.start_button, QtCore.Qt.LeftButton)   # nothing starts from a bad form
    win.start()
    assert win.worker is None and not list(tmp_path.iterdir())

    # save and load the form as a [settings] TOML table; a bad file is refused by name
    win.form.editors["cycles"].setText("4")
    saved = tmp_path / "s.toml"
    win.form.save(saved)
    win.form.editors["cycles"].setText("1")
    win.form.load(saved)
    assert win.form.text("cycles") == "4" and win.form.text("approach_speed") == "150 um/s"
    bad = tmp_path / "bad.toml"
    bad.write_text('[settings]\nno_such_setting = 3\n')
    from capillab.daq.errors import ConfigError

    with pytest.raises(ConfigError, match="no_such_setting"):
        win.form.load(bad)


def test_gui_refuses_bad_settings_before_any_window(monkeypatch):
    """In this process (tests/clirun.py), with the window (and the Qt application it makes)
    replaced by a failure: a command that reached the window exits 1 naming it, not 2 with
    the refusal, and never waits on a window that no one closes."""
    from clirun import run_cli

    from capillab.daq import gui_cli

    def no_window(**kwargs):
        raise AssertionError(f"a window was opened: {sorted(kwargs)}")

    monkeypatch.setattr(gui_cli, "_run_window", no_window)
    env = {"QT_QPA_PLATFORM": "offscreen"}
    r = run_cli("gui", "--sim", "--set", "cycles=two", "--autostart", "--quit-when-done", env=env)
    assert r.returncode == 2 and "cycles" in r.stderr
    r = run_cli("watch", "/nonexistent.h5", env=env)
    assert r.returncode == 2 and "no such file" in r.stderr
    r = run_cli("gui", "--sim", "--quit-when-done", env=env)
    assert r.returncode == 2 and "--quit-when-done: goes with --autostart" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def _finished_pull_off(path):
    """A small pull-off run file written by the recorder (one cycle, known peak)."""
    from capillab.daq.recorder import RunRecorder

    rec = RunRecorder(path, "pull-off", {"settings": {"cycles": 1}, "simulated": True},
                      {"force": "N", "deflection": "m", "stage_position": "m"})
    t = np.linspace(0, 6, 3001)
    pos = np.interp(t, [0, 3, 6], [5.4e-3, 5.05e-3, 5.45e-3])
    force = np.where((t > 2.5) & (t < 5.0), -290e-6 * np.sin(np.pi * (t - 2.5) / 2.5), 0.0)
    rec.record_block("force", t, force)
    rec.record_block("deflection", t, force / 5.0)
    rec.record_block("stage_position", t, pos)
    for kind, when in (("approach", 0.1), ("jump-in", 2.5), ("contact", 3.0), ("retract", 3.2),
                       ("rupture", 5.0), ("retracted", 5.9)):
        rec.event(kind, t=when, cycle=0)
    rec.event("interlock", t=6.5, detail="interlock: force -0.0041 N outside [-0.004, 0.004] N (test)")
    rec.close("completed")
    return path


def test_review_opens_a_finished_file(qtbot, tmp_path):
    path = _finished_pull_off(tmp_path / "done.h5")
    win = _window(qtbot, review=str(path))
    win.refresh()
    assert win.start_button.isEnabled() is False
    assert set(win.stream_plots.curves) == {"force", "deflection", "stage_position"}
    curve = win.stream_plots.curves["force"]
    x, y = curve.xData, curve.yData
    assert len(x) > 100 and np.min(y) == pytest.approx(-290e-6, rel=1e-3)
    assert win.events.rowCount() == 7
    marks_x, _ = (win.protocol_plot.marks["rupture"].xData, None)
    assert len(marks_x) == 1
    assert win.protocol_plot.table.rowCount() == 1       # the cycle table, from the same analysis
    assert float(win.protocol_plot.table.item(0, 1).text()) == pytest.approx(290.0, rel=0.01)
    assert win.stream_plots.tripped.startswith("interlock")  # a trip is shown in red
    assert "TRIP" in win.banner.text()
    # the trip after the last sample: the time axis still reaches it, the title names its time
    # and stays short (a long one widened the plot column under the tabs), quantities in prefixes
    plot = next(iter(win.stream_plots.plots.values()))
    assert plot.viewRange()[0][1] >= 6.5
    assert "6.500 s" in plot.titleLabel.text and len(plot.titleLabel.text) < 120
    assert "-4.1 mN outside [-4 mN, 4 mN]" in win.banner.text()
    assert win.stream_plots.width() + win.tabs.width() <= win.width()
    assert win.runs.rowCount() == 1 and win.runs.item(0, 2).text() == "completed"
    assert win.exit_code == 0
    # no emergency stop over a file; its settings readable, in the protocol's order
    assert not win.estop_button.isVisibleTo(win)
    shown = win.form_area.widget().text()
    assert "cycles = 1" in shown
    shot = tmp_path / "review.png"
    win.save_screenshot(shot)
    assert shot.stat().st_size > 10_000


def _run_button(qtbot, win, until, timeout=60_000):
    from PySide6 import QtCore

    qtbot.mouseClick(win.start_button, QtCore.Qt.LeftButton)
    assert win.worker is not None and not win.start_button.isEnabled()
    qtbot.waitUntil(until, timeout=timeout)


@pytest.mark.slow
def test_start_a_simulated_pull_off_from_the_button(qtbot, tmp_path):
    win = _window(qtbot, protocol="pull-off", sim=True, overrides=FAST, out_dir=str(tmp_path))
    _run_button(qtbot, win, lambda: win.stream_plots.points_drawn > 50)
    win.tabs.setCurrentWidget(win.camera)          # the camera view measures only when shown
    assert win.abort_button.isEnabled() and win.estop_button.isEnabled()
    # the first frame is the dry reference (nothing to measure); then the bridge at contact
    qtbot.waitUntil(lambda: (win.camera._drawn or {}).get("points") is not None, timeout=90_000)
    # the frames of the bridge, measured off the GUI thread, with what the pipeline used drawn
    assert len(win.camera.edges.getData()[0]) > 50 and len(win.camera.fits) == 4
    assert "angles top left" in win.camera.numbers.text()
    qtbot.waitUntil(lambda: win.outcome is not None, timeout=90_000)
    win.refresh()
    out = win.outcome
    assert out.status == "completed", out.reason
    assert win.exit_code == 0 and win.start_button.isEnabled()
    assert len(win.protocol_plot.curve.xData) > 50
    assert len(win.protocol_plot.marks["contact"].xData) == 1
    assert win.protocol_plot.table.rowCount() == 1
    assert "interlocks" in win.bench_panel.limits.text() and "force" in win.bench_panel.limits.text()
    run = read_run(out.run_file)
    assert run.status == "completed" and run.meta("settings")["cycles"] == 1
    assert abs(run.results["pull_off_force"][0] - float(win.protocol_plot.table.item(0, 1).text()) * 1e-6) < 20e-6


@pytest.mark.slow
def test_pause_resume_and_abort_from_the_buttons(qtbot, tmp_path):
    from PySide6 import QtCore

    win = _window(qtbot, protocol="pull-off", sim=True, overrides=FAST, out_dir=str(tmp_path))
    kinds = lambda: [e.kind for e in win.source.events()]   # noqa: E731
    _run_button(qtbot, win, lambda: "approach" in kinds())
    qtbot.mouseClick(win.pause_button, QtCore.Qt.LeftButton)
    assert win.pause_button.text() == "Resume"
    qtbot.waitUntil(lambda: "pause" in kinds(), timeout=10_000)
    n_paused = win.source.total("force")
    qtbot.wait(300)
    assert win.source.total("force") > n_paused        # paused: still recording
    qtbot.mouseClick(win.pause_button, QtCore.Qt.LeftButton)
    qtbot.waitUntil(lambda: "resume" in kinds(), timeout=10_000)
    qtbot.mouseClick(win.abort_button, QtCore.Qt.LeftButton)
    qtbot.waitUntil(lambda: win.outcome is not None, timeout=30_000)
    assert win.outcome.status == "aborted", win.outcome.reason
    assert win.exit_code == 1
    run = read_run(win.outcome.run_file)
    recorded = [e.kind for e in run.events]
    assert recorded.index("pause") < recorded.index("resume") < recorded.index("abort")
    assert "aborted by operator" in run.attrs["reason"]
    assert "stop" in recorded[recorded.index("abort"):]
