"""A protocol and its simulated bench defined here, in the test, and nowhere else: registered
at run time (``protocols.register``, ``simulators.registry.register``), the protocol gets a
live window with its declared plot, a NeXus default plot, a report figure and reanalysis
through its ``VIEWS`` alone. The window, the NeXus writer, the figures and reanalysis name no
protocol."""
from __future__ import annotations

import ast
import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("QT_LOGGING_RULES", "qt.qpa.*=false")

from pathlib import Path  # noqa: E402

import h5py  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from capillab import protocols  # noqa: E402
from capillab.analysis.events import EventKind  # noqa: E402
from capillab.daq.settings import Setting  # noqa: E402
from capillab.drivers.interfaces import BufferedInput  # noqa: E402
from capillab.protocols.acquire import blocks  # noqa: E402
from capillab.protocols.base import LivePlot, Protocol, Views  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NAME, BENCH = "test-spring", "test-spring"
STIFFNESS = 2.0          # N/m, the simulated spring's
RAMP = 1e-6              # m/s, the extension's rate
NOISE = 1e-8             # N, the force channel's noise (1 V per uN)


def _segment_starts(t0: float, t1: float, n: int) -> np.ndarray:
    return t0 + (t1 - t0) * np.arange(n) / n


def _redetect(run):
    """The segments again from the force stream's span and the (overridden) settings."""
    import dataclasses

    from capillab.analysis.runfile import Event

    t = run.streams["force"].time
    n = int((run.meta("settings", {}) or {})["segments"])
    kept = [e for e in run.events if not (e.kind == "step" and e.cycle >= 0)]
    new = [Event(float(s), "step", i, "segment") for i, s in enumerate(_segment_starts(t[0], t[-1], n))]
    return dataclasses.replace(run, events=sorted(kept + new, key=lambda e: e.time))


def _figures(run, result: dict) -> dict:
    from capillab.analysis.figures import _plt

    plt = _plt()
    fig, ax = plt.subplots()
    ax.errorbar(np.array(result["extension"]) * 1e6, np.array(result["force"]) * 1e6,
                yerr=np.array(result["force_std"]) * 1e6, fmt="o")
    ax.set_xlabel("extension (um)")
    ax.set_ylabel("force (uN)")
    return {"spring": fig}


class Spring(Protocol):
    """Stretch a spring at a constant rate and read its force: the stiffness from the force
    against the extension, averaged per segment."""
    NAME = NAME
    BENCH = BENCH
    ROLES = {"daq": (BufferedInput,)}
    STREAMS = {"extension": "m", "force": "N"}
    ANALYSIS_SETTINGS = frozenset({"segments"})       # the redetect entry point reads it
    SETTINGS = {"duration": Setting(2.0, "s", gt=0, help="stretching time"),
                "rate": Setting(500.0, "Hz", gt=0, help="sampling rate"),
                "segments": Setting(5, kind=int, ge=2, help="points of the force-extension curve")}
    VIEWS = Views(live_streams=("force",),
                  live_plot=LivePlot("xy", "force vs extension", x="extension", y="force"),
                  nexus_plot=("force", "extension"), figures=_figures, redetect=_redetect)

    def __init__(self, settings: dict):
        super().__init__(settings)

    def run(self, ctx) -> None:
        ai = ctx.role("daq", BufferedInput)
        total = int(self.s["rate"] * self.s["duration"])
        block = max(1, total // 20)
        starts = _segment_starts(0.0, total, self.s["segments"]).astype(int)
        mark, done = 0, 0
        with blocks(ctx, ai, self.s["rate"], total, block) as it:
            for times, data in it:
                while mark < len(starts) and starts[mark] < done + len(times):
                    ctx.event(EventKind.STEP, cycle=mark, detail="segment",
                              t=float(times[starts[mark] - done]))
                    mark += 1
                ctx.record_block("extension", times, data[0] * 1e-6)
                ctx.record_block("force", times, data[1] * 1e-6)
                done += len(times)

    @staticmethod
    def analyze(run) -> dict:
        x, f = run.streams["extension"], run.streams["force"]
        starts = sorted(e.time for e in run.events if e.kind == "step" and e.cycle >= 0)
        edges = [*starts, np.inf]
        ext, ext_sd, force, force_sd = [], [], [], []
        for lo, hi in zip(edges[:-1], edges[1:]):
            m = (f.time >= lo) & (f.time < hi)
            n = int(m.sum())
            ext.append(float(x.value[m].mean()))
            ext_sd.append(float(x.value[m].std(ddof=1) / np.sqrt(n)))
            force.append(float(f.value[m].mean()))
            force_sd.append(float(f.value[m].std(ddof=1) / np.sqrt(n)))
        (k, _), cov = np.polyfit(x.value, f.value, 1, cov=True)
        return {"extension": ext, "extension_std": ext_sd, "force": force, "force_std": force_sd,
                "stiffness": float(-k), "stiffness_std": float(np.sqrt(cov[0, 0])),
                "units": {"extension": "m", "force": "N", "stiffness": "N/m"}}

    @staticmethod
    def summary(result: dict) -> str:
        return f"stiffness {result['stiffness']:.4g} +- {result['stiffness_std']:.2g} N/m"


def _bench(bench_cls, request):
    """The spring on a two-channel buffered input: ai0 the extension (1 V per um), ai1 the
    force (1 V per uN) with its noise."""
    from capillab.simulators.daq_sim import SimulatedVoltageInput

    rng = np.random.default_rng(7)
    ai = SimulatedVoltageInput({
        "ai0": lambda t: RAMP * np.asarray(t) * 1e6,
        "ai1": lambda t: -STIFFNESS * RAMP * np.asarray(t) * 1e6 + rng.normal(0, NOISE * 1e6, len(t)),
    }, name="daq")

    class World:
        truth = {"stiffness": STIFFNESS}

    config = {"bench": {"name": BENCH, "simulated": True},
              "instruments": {"daq": {"driver": "simulated-ai", "channels": "ai0,ai1"}},
              "roles": {"daq": "daq"}}
    return bench_cls(World(), [], config, {"daq": ai})


@pytest.fixture(scope="module")
def registered():
    from capillab.simulators import registry

    protocols.register(Spring)
    registry.register(BENCH, registry.BenchSpec("a spring on a buffered input (test)", _bench))
    yield
    del protocols.PROTOCOLS[NAME]
    del registry.REGISTRY[BENCH]


@pytest.fixture(scope="module")
def run_file(registered, tmp_path_factory):
    from capillab.daq.session import RunRequest, run_session

    out = run_session(RunRequest(protocol=NAME, sim=True, assume_yes=True, seed=1,
                                 out_dir=str(tmp_path_factory.mktemp("spring"))))
    assert out.status == "completed", out.reason
    assert out.analysis_error in (None, ""), out.analysis_error
    return out.run_file


def test_the_run_is_analysed_with_its_std(run_file):
    from capillab.analysis.runfile import read_run

    r = read_run(run_file).results
    assert len(r["force"]) == 5 and len(r["force_std"]) == 5
    assert r["stiffness"] == pytest.approx(STIFFNESS, rel=0.02)
    assert 0 < r["stiffness_std"] < 0.02 * STIFFNESS


def test_nexus_default_plot_is_the_declared_relation(run_file):
    from test_nexus_files import nexus_check

    with h5py.File(run_file, "r") as f:
        main = f["entry/main"]
        assert main.attrs["signal"] == "force" and list(main.attrs["axes"]) == ["extension"]
        assert len(main["force"]) == 5 and len(main["force_errors"]) == 5
    assert nexus_check(run_file)[1] == 0


def test_report_has_the_declared_figure(run_file, tmp_path):
    from capillab.daq.report import write_report

    page = write_report(run_file, tmp_path).read_text()
    assert "alt='spring'" in page
    svg = (tmp_path / f"{Path(run_file).stem}.spring.svg").read_text()
    assert "extension (um)" in svg


def test_reanalysis_goes_through_the_declared_entry_point(run_file):
    from capillab.analysis.reanalysis import reanalyze
    from capillab.analysis.runfile import read_run
    from capillab.daq.batch import analyse_path

    row = analyse_path(run_file, settings={"segments": "3"})
    assert row["ok"], row["error"]
    assert len(row["result"]["force"]) == 3            # the segments re-derived from the settings
    assert row["changed"] == {"settings.segments": [5, 3]}
    recorded, _ = reanalyze(read_run(run_file), Spring, {"segments": 3}, redetect=False)
    assert len(recorded["force"]) == 5                 # without it, the recorded segments stand


def test_the_window_shows_the_declared_plots_live_and_in_review(registered, run_file, qtbot, tmp_path):
    pytest.importorskip("pytestqt")
    from capillab.daq.gui.plots import XYPlot
    from capillab.daq.gui.window import MainWindow

    win = MainWindow(protocol=NAME, sim=True, out_dir=str(tmp_path), speed=None, refresh_hz=10)
    qtbot.addWidget(win)
    assert isinstance(win.protocol_plot, XYPlot)
    assert win.tabs.tabText(0) == "force vs extension"
    win.start()
    qtbot.waitUntil(lambda: win.outcome is not None, timeout=120_000)
    assert win.outcome.status == "completed", win.outcome.reason
    win.refresh()
    assert set(win.stream_plots.curves) == {"force"}     # the declared live streams only
    assert "stiffness" in win.results.toPlainText()

    review = MainWindow(review=run_file, refresh_hz=10)
    qtbot.addWidget(review)
    review.refresh()
    x, y = review.protocol_plot.curve.xData, review.protocol_plot.curve.yData
    assert len(x) > 100
    assert np.polyfit(x, y, 1)[0] == pytest.approx(-STIFFNESS, rel=0.02)   # force against extension


CONSUMERS = ["daq/gui/window.py", "daq/gui/plots.py", "daq/nexus.py", "daq/report.py",
             "analysis/figures.py", "analysis/reanalysis.py"]


@pytest.mark.parametrize("path", CONSUMERS)
def test_the_consumers_name_no_protocol(path):
    names = set(protocols.PROTOCOLS)
    tree = ast.parse((ROOT / path).read_text())
    named = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and n.value in names}
    assert named == set()


def test_every_live_model_gives_numbers_for_its_simulated_sample():
    """A live plot's model (``LivePlot.model``, computed before the bench opens) returns the
    numbers the plot draws: the pull-off's model budgets are lists, which a preview built as
    ``{k: float(v)}`` once turned into a TypeError the window only logged (no model line, an
    empty model column)."""
    from capillab.simulators.registry import open_bench

    checked = 0
    for name in list(protocols.PROTOCOLS):
        cls = protocols.load(name)
        live = cls.VIEWS.live_plot
        if live is None or live.model is None or cls.BENCH is None:
            continue
        bench = open_bench(cls.BENCH, in_process=True)
        try:
            model = live.model(bench.config.get("sample") or {})
        finally:
            bench.stop()
        assert model and all(isinstance(v, float) for v in model.values()), (name, model)
        checked += 1
    assert checked, "no live plot declares a model"
