"""calibrate-displacement-sensor: the analog scale (m/V) of a Keyence LC-2440 (or any analog
displacement sensor) against a referenced PI stage's encoder (issue 13). The sensor looks at
a target on the stage (on the lateral bench: the shift laser at the bottom pad's carriage);
the stage steps in one direction only, so the leadscrew's backlash (its encoder is on the
motor, simulators/bench.py) is taken up before the first point and stays a constant offset;
at each step the stage's reported position (its encoder) and the mean sensor reading are
recorded. The sensor's reading against the encoder is a line whose slope is
``scale_driver / scale_true``: the calibrated scale is the driver's scale over the slope.

Uncertainty: the line fit's slope std, with the encoder's resolution as an error in x (the
M-126's 200 nm resolution, Lambert 2010 sec. 5.4.1 beside figure 5.18; uniform, sd 0.2 um /
sqrt 12). The encoder's accuracy over the travel (leadscrew pitch error) is not in the public
material at hand: ASSUMPTION, not included (the simulated encoder has none).

The result goes into the run file and into ``<run>.calibration.toml``, table
``[displacement_sensor]`` (scale, scale_std), which the ``lc-2440`` / ``analog-displacement``
driver's ``calibration_file`` takes and ``analysis.lateral_fit.analyze_static`` can apply.
"""
from __future__ import annotations

import math

import numpy as np

from capillab.analysis import figures, lateral_fit
from capillab.analysis.budget import Input, propagate
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError
from capillab.daq.settings import Setting
from capillab.daq.units import parse_range
from capillab.drivers.interfaces import BufferedInput, ChannelDisplacementSensor, Positioner

from .base import Protocol, Views
from .calibrations import _event_number, _sensor_identity, write_calibration
from .lateral import record
from .motion import Approach, bounded_move, prepare_stage

#: the M-126's resolution (Lambert 2010 sec. 5.4.1: "a 25 mm range with a 200 nm resolution")
ENCODER_RESOLUTION = 0.2e-6


class CalibrateDisplacementSensor(Protocol):
    NAME = "calibrate-displacement-sensor"
    VIEWS = Views(figures=figures.calibrate_displacement_sensor_figures, headline="scale")
    BENCH = "lateral-dry"
    STREAMS = {"reading": "m"}
    ROLES = {"stage": (Positioner,), "daq": (BufferedInput,), "shift": (ChannelDisplacementSensor,)}
    SETTINGS = {
        "origin": Setting(None, "m", help="stage position of the first step"),
        "steps": Setting("0um:1mm:5", kind=str, each="m", help="stage steps from origin, increasing"),
        "approach": Setting(50e-6, "m", ge=0, help="start this far below the first step (takes up backlash)"),
        "velocity": Setting(2e-3, "m/s", gt=0, help="stage velocity between steps"),
        "max_blind_travel": Setting(20e-6, "m", gt=0, le=1e-3, help="a move never runs more than this past "
                                    "the stage's last reading (protocols/motion.py)"),
        "settle": Setting(0.05, "s", ge=0, help="wait on target before recording"),
        "record_time": Setting(0.1, "s", gt=0, help="record per step"),
        "rate": Setting(500.0, "Hz", gt=0, help="sampling rate"),
    }

    def __init__(self, settings):
        self.s = settings
        self.steps = parse_range(settings["steps"], "m", "settings.steps")

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """At least three steps (a slope), increasing (one direction keeps the backlash constant)."""
        try:
            steps = parse_range(settings["steps"], "m", "settings.steps")
        except ConfigError as exc:
            return list(exc.problems)
        if len(steps) < 3:
            return [f"settings.steps: at least three steps are needed for a slope, got {settings['steps']!r}"]
        if any(b <= a for a, b in zip(steps, steps[1:])):
            return [f"settings.steps: must increase (one direction keeps the backlash constant), got "
                    f"{settings['steps']!r}"]
        return []

    def streams(self):
        return dict(self.STREAMS)

    def run(self, ctx) -> None:
        stage = ctx.role("stage", Positioner)
        daq = ctx.role("daq", BufferedInput)
        sensor = ctx.role("shift", ChannelDisplacementSensor)
        o = self.s["origin"]
        prepare_stage(ctx, stage, "the reference stage",
                      positions={"origin + steps - approach": o + self.steps[0] - self.s["approach"],
                                 "origin + last step": o + self.steps[-1]})
        self._move(ctx, stage, o + self.steps[0] - self.s["approach"])
        for i, step in enumerate(self.steps):
            ctx.progress(i, len(self.steps), "steps")
            self._move(ctx, stage, o + step)
            ctx.sleep(self.s["settle"])
            ctx.event(EventKind.POSITION, i, "stage encoder", value=stage.position(), units="m")
            record(ctx, daq, {"reading": sensor}, self.s["rate"], self.s["record_time"])
            ctx.event(EventKind.POSITION_END, i)
        ctx.progress(len(self.steps), len(self.steps), "steps")
        self._move(ctx, stage, o)

    def _move(self, ctx, stage, target: float) -> None:
        """In segments of at most ``max_blind_travel`` past the last reading, with a timeout
        (protocols/motion.bounded_move); nothing recorded on the way (the reading stream holds
        the steps only)."""
        bounded_move(ctx, stage, target, self.s["velocity"], self.s["max_blind_travel"],
                     Approach(streams=(), position_stream=""))

    @staticmethod
    def analyze(run) -> dict:
        s = run.streams["reading"]
        ends = {e.cycle: e.time for e in run.events if e.kind == "position-end"}
        enc, mean = [], []
        for e in run.events:
            if e.kind != "position":
                continue
            m = (s.time >= e.time) & (s.time <= ends.get(e.cycle, s.time[-1]))
            if m.sum() < 3:
                continue
            enc.append(_event_number(e))
            mean.append(float(np.mean(s.value[m])))
        if len(enc) < 3:
            raise ValueError(f"{run.path}: fewer than three stage steps recorded")
        x, y = np.array(enc) - enc[0], np.array(mean) - mean[0]
        fit = lateral_fit.line_fit(x, y)
        a = fit["slope"]
        sx = ENCODER_RESOLUTION / math.sqrt(12.0)
        s_driver = float(_sensor_identity(run, "shift").get("scale") or 0.0)
        if not s_driver > 0:
            raise ValueError(f"{run.path}: the sensor's driver scale is not in the run's instrument identities")
        # the encoder's quantisation (rectangular, GUM F.2.2.1) tilts the slope by at most
        # a sx / sqrt(sum (x - mean)^2): an input of relative std that, beside the fit's scatter
        inputs = [Input("a", "line fit of reading against encoder (scatter)", "A", a, fit["slope_std"], "scatter"),
                  Input("q", "encoder resolution (M-126, 0.2 um, rectangular)", "B", 1.0,
                        sx / math.sqrt(float(((x - x.mean()) ** 2).sum())), "Lambert 2010 sec. 5.4.1")]
        res = propagate(inputs, lambda v: {"slope": v["a"] * v["q"], "scale": s_driver / (v["a"] * v["q"])})
        a_std, slope_budget = res["slope"][1:]
        scale, scale_std, scale_budget = res["scale"]
        out = {"scale": scale, "scale_std": scale_std, "scale_budget": scale_budget, "scale_driver": s_driver,
               "slope": a, "slope_std": a_std, "slope_budget": slope_budget,
               "r2": fit["r2"], "max_residual": fit["max_residual"], "encoder": x.tolist(),
               "reading": y.tolist(), "status": run.status,
               "units": {"scale": "m/V", "scale_std": "m/V", "scale_driver": "m/V", "slope": "", "slope_std": "",
                         "encoder": "m", "reading": "m", "max_residual": "m"}}
        out["calibration_file"] = str(write_calibration(run, "displacement_sensor",
                                                        {"scale": scale, "scale_std": scale_std}))
        return out

    @staticmethod
    def summary(r):
        return (f"sensor scale {r['scale']:.6g} +- {r['scale_std']:.2g} m/V (driver {r['scale_driver']:.6g} m/V; "
                f"slope {r['slope']:.6f}, R^2 {r['r2']:.7f})\ncalibration file: {r['calibration_file']}")


PROTOCOL = CalibrateDisplacementSensor
