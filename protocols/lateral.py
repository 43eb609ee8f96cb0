"""Lateral-shuttle experiments (Lambert 2010, sec. 5.3): the bottom pad shifted by e under a shuttle on two
beams; the shuttle displacement x and the shift e read by LC-2440 lasers on one buffered
input.

- ``lateral-static``: steps of e; at each, settle then record; F = k_sh x against the
  shift e - x, whose slope is the meniscus's lateral stiffness (4.61).
- ``lateral-dynamic``: displace and release the shuttle (an operator step), record the
  ring-down x(t), three repeats fitted three times each (5.3.1).
"""
from __future__ import annotations

from capillab.analysis import figures, lateral_fit
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError
from capillab.daq.settings import Setting
from capillab.daq.units import parse_range
from capillab.drivers.interfaces import BufferedInput, ChannelDisplacementSensor, Positioner

from .acquire import blocks
from .base import LivePlot, Protocol, Views
from .motion import Approach, bounded_move, prepare_stage


def record(ctx, daq, sensors: dict, rate: float, duration: float) -> None:
    """Acquire ``duration`` s at ``rate`` from ``daq`` and record each sensor's stream."""
    with blocks(ctx, daq, rate, int(round(rate * duration)), max(1, int(rate / 10))) as it:
        for t, data in it:
            for stream, sensor in sensors.items():
                ctx.record_block(stream, t, sensor.to_displacement(data[sensor.channel]))


#: the shift stage's speed for every move, m/s (the plan's step times use it too)
SHIFT_SPEED = 0.2e-3


class _Lateral(Protocol):
    BENCH = "lateral"
    STREAMS = {"x": "m", "e": "m"}
    ROLES = {"stage": (Positioner,), "daq": (BufferedInput,), "shuttle": (ChannelDisplacementSensor,),
             "shift": (ChannelDisplacementSensor,)}
    COMMON = {
        "origin": Setting(None, "m", help="stage position of zero shift"),
        "rate": Setting(1000.0, "Hz", gt=0, help="sampling rate of the lasers"),
        "shuttle_stiffness": Setting(0.0, "N/m", ge=0,
                                     help="k_sh from calibrate-shuttle (0: the bench's [sample] value)"),
        "max_blind_travel": Setting(20e-6, "m", gt=0, le=1e-3, help="a move of the shift stage never runs "
                                    "more than this past its last reading",
                                    why="a segment longer than a millimetre is no bound on this bench"),
    }

    def _move(self, ctx, stage, target: float) -> None:
        """The shift stage to ``target`` at SHIFT_SPEED in bounded segments, read every 10 ms,
        with a timeout (protocols/motion.bounded_move)."""
        bounded_move(ctx, stage, target, SHIFT_SPEED, self.s["max_blind_travel"],
                     Approach((), "", poll=0.01))

    def _prepare(self, ctx):
        stage = ctx.role("stage", Positioner)
        prepare_stage(ctx, stage, "the shift stage")
        self._move(ctx, stage, self.s["origin"])
        return stage, ctx.role("daq", BufferedInput), {"x": ctx.role("shuttle", ChannelDisplacementSensor),
                                                       "e": ctx.role("shift", ChannelDisplacementSensor)}


class LateralStatic(_Lateral):
    NAME = "lateral-static"
    #: reanalysis: the shuttle's stiffness turns its deflection into the force
    ANALYSIS_SETTINGS = frozenset({"shuttle_stiffness"})
    VIEWS = Views(nexus_plot=("force", "shift"), figures=figures.lateral_static_figures,
                  headline="force_shift")
    SETTINGS = {**_Lateral.COMMON,
                "shifts": Setting("0um:60um:7", kind=str, each="m", help="pad shifts e, start:stop:count or one value"),
                "settle": Setting(2.0, "s", ge=0, help="wait after each step"),
                "record_time": Setting(0.5, "s", gt=0, help="record per step")}

    def __init__(self, settings: dict):
        super().__init__(settings)
        self.shifts = parse_range(settings["shifts"], "m", "settings.shifts")

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """At least three shifts: the force against the shift is fitted with a slope and its
        uncertainty."""
        try:
            shifts = parse_range(settings["shifts"], "m", "settings.shifts")
        except ConfigError as exc:
            return list(exc.problems)
        if len(shifts) < 3:
            return [f"settings.shifts: at least three shifts are needed for a slope, got {len(shifts)} "
                    f"({settings['shifts']!r})"]
        return []

    def run(self, ctx) -> None:
        stage, daq, sensors = self._prepare(ctx)
        for i, e in enumerate(self.shifts):
            ctx.progress(i, len(self.shifts), "shifts")
            self._move(ctx, stage, self.s["origin"] + e)
            ctx.sleep(self.s["settle"])
            ctx.event(EventKind.RECORD, i, f"shift {e:.6g} m")
            record(ctx, daq, sensors, self.s["rate"], self.s["record_time"])
            ctx.event(EventKind.RECORD_END, i)
        ctx.progress(len(self.shifts), len(self.shifts), "shifts")
        self._move(ctx, stage, self.s["origin"])

    def plan(self) -> list[float]:
        """Per shift: the step at the shift stage's 0.2 mm/s, the settling wait and the record."""
        steps = [abs(b - a) for a, b in zip([0.0, *self.shifts[:-1]], self.shifts)]
        return [d / SHIFT_SPEED + self.s["settle"] + self.s["record_time"] for d in steps]

    def hold(self, ctx):
        ctx.role("stage", Positioner).halt()

    @staticmethod
    def analyze(run) -> dict:
        return lateral_fit.analyze_static(run)

    @staticmethod
    def summary(r: dict) -> str:
        text = (f"lateral stiffness {r['lateral_stiffness']:.4g} +- {r['lateral_stiffness_std']:.2g} N/m "
                f"(R^2 {r['r2']:.5f}, k_sh {r['shuttle_stiffness']:.4g} N/m)")
        if "model_lateral_stiffness" in r:
            text += (f"\nmodel: pi R gamma / h = {r['model_lateral_stiffness']:.4g} N/m; full integral (4.58) "
                     f"over the same shifts {r['model_lateral_stiffness_integral']:.4g} N/m")
        return text


class LateralDynamic(_Lateral):
    NAME = "lateral-dynamic"
    #: reanalysis: the ring-down fit's skips and the stiffnesses it takes as known
    ANALYSIS_SETTINGS = frozenset({"shuttle_stiffness", "fit_skips", "lateral_stiffness"})
    VIEWS = Views(live_plot=LivePlot("decay", "decay"), figures=figures.lateral_dynamic_figures,
                  headline="decay")
    SETTINGS = {**_Lateral.COMMON,
                "displacement": Setting(200e-6, "m", gt=0, help="how far the shuttle is pushed before release"),
                "repeats": Setting(3, kind=int, ge=1, help="releases"),
                "record_time": Setting(3.0, "s", gt=0, help="record per release"),
                "fit_skips": Setting("0.02,0.05,0.1", kind=str, each="", ge=0, lt=1,
                                     help="fractions skipped before each of the fits"),
                "lateral_stiffness": Setting(0.0, "N/m", ge=0,
                                             help="k_c from lateral-static (0: the model's pi R gamma / h)")}

    def run(self, ctx) -> None:
        stage, daq, sensors = self._prepare(ctx)
        for i in range(self.s["repeats"]):
            ctx.progress(i, self.s["repeats"], "releases")
            ctx.prompt(f"push the shuttle by {self.s['displacement'] * 1e6:g} um, hold it still, then release it",
                       action="release", displacement=self.s["displacement"])
            ctx.event(EventKind.RELEASE, i)
            record(ctx, daq, sensors, self.s["rate"], self.s["record_time"])
            ctx.event(EventKind.REPEAT_END, i)
        ctx.progress(self.s["repeats"], self.s["repeats"], "releases")

    def plan(self) -> list[float]:
        """Per release: the record (the operator's push and release take no planned time)."""
        return [self.s["record_time"]] * self.s["repeats"]

    @staticmethod
    def analyze(run) -> dict:
        return lateral_fit.analyze_dynamic(run)

    @staticmethod
    def summary(r: dict) -> str:
        text = (f"tau_c = {r['tau_c']:.4g} +- {r['tau_c_std']:.2g} s over {r['fits']} fits "
                f"(SNR {r['snr']:.3g}, {r['fitted_form']})")
        if "tau_d" in r:
            text += (f"\ntau = {r['tau']:.4g} s, tau_d = {r['tau_d']:.4g}; alpha = {r['alpha']:.4g}, "
                     f"m~ = {r['mass_ratio']:.4g}: model tau_d = {r['model_tau_d']:.4g} ({r['regime']})")
        return text
