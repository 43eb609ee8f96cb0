"""Calibrations (Lambert 2010, sec. 5.2.1, 5.3.1): the beam's stiffness by proof masses (linearity as in
figure 5.4) and the shuttle's stiffness by its free resonance with the known mass and by a
known force. Results go into the run file and into a calibration file beside it
(``<run>.calibration.toml``), which a bench config can take its values from.

calibrate-shuttle (issue 13): the resonance needs no length scale (a frequency and the weighed
mass), so its value is the calibrated ``stiffness`` (with the ring-down fit's std; the shuttle
mass taken exact). The known force's displacement, read by the shuttle laser, gives k times the
laser's scale error, so the ratio of the two is the laser's analog scale: written as a
``[displacement_sensor]`` table (scale, scale_std) in the same file, for the ``lc-2440``
driver's ``calibration_file`` (the proof mass over the pulley is taken exact and the pulley
frictionless: ASSUMPTION, not in the std)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from capillab.analysis import figures, lateral_fit
from capillab.analysis.budget import Input, propagate
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError
from capillab.daq.settings import Setting
from capillab.daq.units import parse_quantity
from capillab.drivers.interfaces import (
    BeamForceSensor,
    BufferedInput,
    Camera,
    ChannelDisplacementSensor,
    Positioner,
)

from .base import Protocol, Views
from .lateral import record
from .motion import Approach, bounded_move, prepare_stage

G = 9.81
#: the resolution of the balance that weighs the shuttle when [sample] gives no
#: shuttle_mass_std: an analytical balance's 0.1 mg readability (assumed)
SHUTTLE_BALANCE_READABILITY = 0.1e-6


def _event_number(event) -> float:
    """An event's number: its ``value`` field (format 1.1 on); files of format 1.0 carried it
    as the first word of the detail text."""
    value = float(event.value)
    return value if math.isfinite(value) else float(event.detail.split()[0])


def write_calibration(run, table: str, values: dict, extra: dict | None = None) -> Path:
    """``<run>.calibration.toml`` with ``[table]`` = ``values`` (and any ``extra`` tables)."""
    path = Path(str(run.path)[:-3] + ".calibration.toml")
    lines = [f"# from {Path(run.path).name}"]
    for name, items in {table: values, **(extra or {})}.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {float(v)!r}" for k, v in items.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def _mean_std(values) -> float:
    """The standard uncertainty of a mean of readings: their scatter / sqrt(n), never below a
    reading step's (the smallest difference between readings; rectangular, GUM F.2.2.1) / sqrt(12)
    when the readings do not scatter past it."""
    v = np.asarray(values, float)
    if len(v) < 2:
        return 0.0
    steps = np.diff(np.unique(v))
    step = float(steps.min()) if len(steps) else 0.0
    return max(float(np.std(v, ddof=1)) / math.sqrt(len(v)), step / math.sqrt(12.0))


def _sensor_identity(run, role: str) -> dict:
    """The identity the run recorded for the instrument in ``role`` (from its bench config)."""
    return lateral_fit._role_identity(run, role)


#: a slip gauge's limit deviation from its nominal length: ISO 3650 grade 1, +-0.20 um up to
#: 10 mm (the gauge's grade is not recorded: grade 1 assumed)
GAUGE_TOLERANCE = 0.20e-6


def propagate_one(name: str, inputs: list, formula) -> tuple[float, list[dict]]:
    """(combined std, budget) of one result from ``inputs`` through ``formula`` (analysis.budget
    ``propagate``, the uncertainties package's derivatives)."""
    _value, std, budget = propagate(inputs, lambda x: {name: formula(x)})[name]
    return std, budget


def _k_of(x: dict, budget: list[dict], k: float):
    """The resonance stiffness as a function of its budget's inputs (named r0, r1, ...): its
    value plus each input's deviation times its sensitivity (first order, as propagated)."""
    return k + sum((x[f"r{j}"] - c["value"]) * c["sensitivity"] for j, c in enumerate(budget))


#: calibrate-beam's move to the approach start, m/s (the pull-off travel_speed default)
BEAM_TRAVEL_SPEED = 1e-3


class CalibrateBeam(Protocol):
    NAME = "calibrate-beam"
    VIEWS = Views(nexus_plot=("deflection", "masses"), figures=figures.calibrate_beam_figures,
                  headline="stiffness")
    BENCH = "pull-off"
    STREAMS = {"deflection": "m"}
    ROLES = {"stage": (Positioner,), "force": (BeamForceSensor,)}
    SETTINGS = {
        "masses": Setting("0,5mg,10mg,20mg,50mg", kind=str, each="kg", ge=0, help="proof masses, comma-separated"),
        "samples": Setting(50, kind=int, ge=1, help="readings averaged per mass"),
        "settle": Setting(0.3, "s", ge=0, help="wait after hanging each mass"),
        "approach_start": Setting(None, "m", help="stage position well away from the beam"),
        "approach_limit": Setting(None, "m", help="(unused here; shared with pull-off)"),
    }

    SETTINGS = {**SETTINGS,
                "max_sample_gap": Setting(0.1, "s", help="(the pull-off bench's watchdog setting)"),
                "max_blind_travel": Setting(20e-6, "m", help="the move to approach_start never runs more than "
                                                             "this past the stage's last reading")}

    def __init__(self, settings):
        self.s = settings
        self.masses = [parse_quantity(m, "kg", "settings.masses") for m in settings["masses"].split(",")]

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """At least three proof masses: the beam's stiffness is a slope with its uncertainty."""
        try:
            masses = [parse_quantity(m, "kg", "settings.masses") for m in settings["masses"].split(",")]
        except ConfigError as exc:
            return list(exc.problems)
        if len(masses) < 3:
            return [f"settings.masses: at least three masses, got {settings['masses']!r}"]
        return []

    def streams(self):
        return dict(self.STREAMS)

    def run(self, ctx) -> None:
        stage = ctx.role("stage", Positioner)
        beam = ctx.role("force", BeamForceSensor)
        prepare_stage(ctx, stage)
        # away from the beam in bounded segments, read every 10 ms, with a timeout
        bounded_move(ctx, stage, self.s["approach_start"], BEAM_TRAVEL_SPEED, self.s["max_blind_travel"],
                     Approach((), "", poll=0.01))
        for i, m in enumerate(self.masses):
            ctx.progress(i, len(self.masses), "masses")
            ctx.prompt(f"hang the {m * 1e6:g} mg proof mass on the beam", action="hang_mass", mass=m)
            ctx.sleep(self.s["settle"])
            ctx.event(EventKind.MASS, i, "proof mass hung", value=m, units="kg")
            for _ in range(self.s["samples"]):
                ctx.record("deflection", ctx.clock(), beam.deflection())
                ctx.checkpoint()
            ctx.event(EventKind.MASS_END, i)
        ctx.prompt("take the proof masses off the beam", action="hang_mass", mass=0.0)

    @staticmethod
    def analyze(run) -> dict:
        s = run.streams["deflection"]
        ends = {e.cycle: e.time for e in run.events if e.kind == "mass-end"}
        masses, defl, sigma = [], [], []
        for e in run.events:
            if e.kind == "mass":
                m = (s.time >= e.time) & (s.time <= ends.get(e.cycle, s.time[-1]))
                masses.append(_event_number(e))
                defl.append(float(np.mean(s.value[m])))
                sigma.append(_mean_std(s.value[m]))
        force = np.array(masses) * G
        d = np.array(defl) - defl[0]
        fit = lateral_fit.line_fit(-d, force)          # weight pulls the beam towards -z
        # a few masses read by a quantised sensor can sit on a line to the last digit: the slope's
        # std is never below what the means' own stds give (sigma_d propagated through k = F / d)
        x = -d - np.mean(-d)
        floor = abs(fit["slope"]) * math.sqrt(float(np.sum((x * np.array(sigma)) ** 2))) / float(np.sum(x * x)) \
            if np.any(x) else 0.0
        fit["slope_std"] = max(fit["slope_std"], floor)
        full_scale = float(np.max(np.abs(force))) or 1.0
        # the proof masses: each weight's class-E2 MPE (OIML R 111-1), rectangular; the slope
        # moves by their relative error (taken as one common factor: the worst case)
        from .calibrate_force_sensor import mass_tolerance  # it imports this module

        rel = [mass_tolerance(m) / math.sqrt(3.0) / m for m in masses if m > 0]
        fit["slope_std"], budget = propagate_one("stiffness", [
            Input("k", "line fit of weight against deflection (scatter, or the means' stds)", "A", fit["slope"],
                  fit["slope_std"], "scatter"),
            Input("m", "proof masses (OIML R 111 class E2, rectangular)", "B", 1.0,
                  float(np.sqrt(np.mean(np.square(rel)))) if rel else 0.0, "OIML R 111-1 MPE")],
            lambda x: x["k"] * x["m"])
        out = {"stiffness": fit["slope"], "stiffness_std": fit["slope_std"], "stiffness_budget": budget,
               "r2": fit["r2"],
               "linearity": fit["max_residual"] / full_scale, "masses": masses, "deflection": d.tolist(),
               "status": run.status,
               "units": {"stiffness": "N/m", "stiffness_std": "N/m", "masses": "kg", "deflection": "m",
                         "linearity": "fraction of full scale"}}
        out["calibration_file"] = str(write_calibration(run, "beam", {"stiffness": fit["slope"],
                                                                     "stiffness_std": fit["slope_std"]}))
        return out

    @staticmethod
    def summary(r):
        return (f"beam stiffness {r['stiffness']:.5g} +- {r['stiffness_std']:.2g} N/m, R^2 {r['r2']:.6f}, "
                f"linearity {100 * r['linearity']:.3f} % of full scale\ncalibration file: {r['calibration_file']}")


class CalibrateShuttle(Protocol):
    NAME = "calibrate-shuttle"
    #: reanalysis: the mass of k = m (w^2 + 1/tau^2)
    ANALYSIS_SETTINGS = frozenset({"shuttle_mass"})
    VIEWS = Views(figures=figures.calibrate_shuttle_figures, headline="ringdown")
    BENCH = "lateral-dry"
    STREAMS = {"x": "m", "e": "m"}
    ROLES = {"daq": (BufferedInput,), "shuttle": (ChannelDisplacementSensor,),
             "shift": (ChannelDisplacementSensor,)}
    SETTINGS = {
        "origin": Setting(None, "m", help="stage position of zero shift"),
        "rate": Setting(500.0, "Hz", gt=0, help="sampling rate"),
        "displacement": Setting(0.5e-3, "m", gt=0, help="release amplitude for the resonance"),
        "ring_time": Setting(8.0, "s", gt=0, help="record of the free ring-down"),
        "proof_mass": Setting(0.1e-3, "kg", gt=0, help="mass hung over the pulley for the known force"),
        "force_time": Setting(8.0, "s", gt=0, help="record under the known force"),
        "shuttle_mass": Setting(0.0, "kg", ge=0, help="the shuttle's equivalent mass (0: the bench's [sample])"),
    }

    def __init__(self, settings):
        self.s = settings

    def streams(self):
        return dict(self.STREAMS)

    def run(self, ctx) -> None:
        daq = ctx.role("daq", BufferedInput)
        sensors = {"x": ctx.role("shuttle", ChannelDisplacementSensor),
                   "e": ctx.role("shift", ChannelDisplacementSensor)}
        ctx.event(EventKind.BASELINE)
        record(ctx, daq, sensors, self.s["rate"], 0.5)
        ctx.event(EventKind.BASELINE_END)
        ctx.prompt(f"push the shuttle by {self.s['displacement'] * 1e3:g} mm and release it", action="release",
                   displacement=self.s["displacement"])
        ctx.event(EventKind.RELEASE, 0)
        record(ctx, daq, sensors, self.s["rate"], self.s["ring_time"])
        ctx.event(EventKind.REPEAT_END, 0)
        ctx.prompt(f"hang the {self.s['proof_mass'] * 1e3:g} g mass over the pulley", action="apply_force",
                   force=self.s["proof_mass"] * G)
        ctx.event(EventKind.FORCE, 0, "known force applied", value=self.s["proof_mass"] * G, units="N")
        record(ctx, daq, sensors, self.s["rate"], self.s["force_time"])
        ctx.event(EventKind.FORCE_END, 0)
        ctx.prompt("take the mass off the pulley", action="apply_force", force=0.0)

    @staticmethod
    def analyze(run) -> dict:
        s = run.streams["x"]
        ev = {e.kind: e for e in run.events}
        settings = run.meta("settings", {}) or {}
        sample = run.meta("sample", {}) or {}
        mass = float(settings.get("shuttle_mass") or 0) or float(sample["shuttle_mass"])
        base = (s.time >= ev["baseline"].time) & (s.time <= ev["baseline-end"].time)
        x0 = float(np.mean(s.value[base]))
        ring = (s.time >= ev["release"].time) & (s.time <= ev["repeat-end"].time)
        r = lateral_fit.fit_ringdown(s.time[ring], s.value[ring])
        w, tau = r["omega"], r["tau_c"]
        k_res = mass * (w ** 2 + 1.0 / tau ** 2)
        # the fit's covariance, and the weighed mass: [sample] shuttle_mass_std, else an
        # analytical balance's 0.1 mg readability (rectangular, GUM 4.3.7)
        mass_std = float(sample.get("shuttle_mass_std") or 0.0) or SHUTTLE_BALANCE_READABILITY / math.sqrt(12.0)
        k_res_std, k_res_budget = propagate_one("k", [
            Input("w", "ring-down angular frequency (fit)", "A", w, r.get("omega_std", 0.0), "scatter"),
            Input("tau", "ring-down time constant (fit)", "A", tau, r["tau_c_std"], "scatter"),
            Input("m", "shuttle mass (weighed)", "B", mass, mass_std,
                  "[sample] shuttle_mass_std" if sample.get("shuttle_mass_std") else "a 0.1 mg balance's readability")],
            lambda x: x["m"] * (x["w"] ** 2 + 1.0 / x["tau"] ** 2))
        held = (s.time >= ev["force"].time) & (s.time <= ev["force-end"].time)
        rf = lateral_fit.fit_ringdown(s.time[held], s.value[held])
        force = _event_number(ev["force"])
        moved = rf["offset"] - x0
        x0_std = float(np.std(s.value[base], ddof=1)) / math.sqrt(max(int(base.sum()), 1))
        moved_std = math.hypot(rf.get("offset_std", 0.0), x0_std)
        k_force = force / moved
        k_force_std = abs(k_force) * moved_std / abs(moved)
        # the resonance needs no length scale (a frequency and the weighed mass); the known force
        # divides by the laser's displacement, so their ratio is the shuttle laser's gain error:
        # x_read = (s_driver / s_true) x, k_force = k (s_true / s_driver)
        s_driver = float(_sensor_identity(run, "shuttle").get("scale") or 0.0) or float("nan")
        ratio = k_force / k_res
        ratio_std, ratio_budget = propagate_one("s", [
            Input("kf", "known-force stiffness (displacement scatter)", "A", k_force, k_force_std, "scatter"),
            *[Input(f"r{j}", c["name"], c["type"], c["value"], c["std"], c["source"])
              for j, c in enumerate(k_res_budget)]],
            lambda x: s_driver * x["kf"] / _k_of(x, k_res_budget, k_res))
        ratio_std /= abs(s_driver) if s_driver > 0 else float("nan")
        # the known-force method's budget: the displacement's scatter and the shuttle laser's
        # scale (its gain tolerance or calibration; the resonance needs none)
        from capillab.analysis.budget import combine, component, relative

        ident = _sensor_identity(run, "shuttle")
        scale_std = float(ident.get("scale_std") or 0.0)
        force_budget = [component("displacement under the known force (scatter)", "A", k_force, k_force_std, 1.0,
                                  "scatter")]
        if scale_std and s_driver > 0:
            force_budget.append(relative("shuttle sensor scale", "B", scale_std / s_driver, k_force,
                                         str(ident.get("calibration") or "bench config"), value=s_driver, power=-1.0))
        k_force_std, force_budget = combine(force_budget)
        # the combined value: the resonance method's, its std covering the two methods'
        # disagreement (rectangular, half-width the difference)
        stiffness_std, stiffness_budget = combine([
            component("resonance (ring-down fit and the weighed shuttle mass)", "A", k_res, k_res_std, 1.0,
                      "scatter; [sample] shuttle_mass_std" if sample.get("shuttle_mass_std")
                      else "scatter; a 0.1 mg balance's readability"),
            component("disagreement of the resonance and known-force methods", "B", k_force - k_res,
                      abs(k_force - k_res) / math.sqrt(3.0), 1.0, "the known-force method")])
        out = {"stiffness_resonance": k_res, "stiffness_resonance_std": k_res_std,
               "stiffness_resonance_budget": k_res_budget, "sensor_scale_budget": ratio_budget,
               "resonance_frequency": w / (2 * math.pi), "stiffness_force": k_force,
               "stiffness_force_std": k_force_std, "stiffness_force_budget": force_budget,
               "stiffness": k_res, "stiffness_std": stiffness_std, "stiffness_budget": stiffness_budget,
               "methods_difference": k_force - k_res,
               "agreement": abs(k_res - k_force) / k_res, "shuttle_mass": mass,
               "sensor_scale": s_driver * ratio, "sensor_scale_std": s_driver * ratio_std,
               "sensor_scale_driver": s_driver, "status": run.status,
               "units": {"stiffness_resonance": "N/m", "stiffness_force": "N/m", "stiffness": "N/m",
                         "stiffness_std": "N/m", "stiffness_resonance_std": "N/m", "stiffness_force_std": "N/m",
                         "resonance_frequency": "Hz", "shuttle_mass": "kg", "agreement": "fraction",
                         "sensor_scale": "m/V", "sensor_scale_std": "m/V", "sensor_scale_driver": "m/V",
                         "methods_difference": "N/m"}}
        out["calibration_file"] = str(write_calibration(run, "shuttle", {
            "stiffness": k_res, "stiffness_std": stiffness_std, "stiffness_resonance": k_res,
            "stiffness_force": k_force, "stiffness_force_std": k_force_std},
            extra={"displacement_sensor": {"scale": s_driver * ratio, "scale_std": s_driver * ratio_std}}))
        return out

    @staticmethod
    def summary(r):
        return (f"shuttle stiffness: {r['stiffness_resonance']:.4g} +- {r['stiffness_std']:.2g} N/m by resonance "
                f"(the std covers the methods' difference) "
                f"({r['resonance_frequency']:.4g} Hz), {r['stiffness_force']:.4g} N/m by a known force; they "
                f"agree within {100 * r['agreement']:.2f} % (the shuttle laser's scale: "
                f"{r['sensor_scale']:.5g} +- {r['sensor_scale_std']:.2g} m/V)\n"
                f"calibration file: {r['calibration_file']}")


class CalibrateCamera(Protocol):
    NAME = "calibrate-camera"
    #: reanalysis: the gauge length the pixel size is measured against
    ANALYSIS_SETTINGS = frozenset({"gauge"})
    VIEWS = Views(figures=figures.calibrate_camera_figures, headline="scale")
    BENCH = "camera"
    STREAMS: dict = {}
    ROLES = {"camera": (Camera,)}
    SETTINGS = {
        "gauge": Setting(1e-3, "m", gt=0, help="thickness of the slip gauge"),
        "frames": Setting(5, kind=int, ge=1, help="frames of the gauge to average"),
        "width": Setting(1024, kind=int, ge=1, help="frame width of the camera (for the run file)"),
        "height": Setting(768, kind=int, ge=1, help="frame height of the camera"),
    }

    def __init__(self, settings):
        self.s = settings
        if settings["frames"] < 1:
            raise ConfigError("setting frames must be at least 1")

    def streams(self):
        return {}

    def images(self, bench_config) -> dict:
        return {"camera": (self.s["height"], self.s["width"])}

    def run(self, ctx) -> None:
        cam = ctx.role("camera", Camera)
        ctx.prompt(f"place the {self.s['gauge'] * 1e3:g} mm slip gauge in the field of view", action="show_gauge")
        for _i in range(self.s["frames"]):
            frame = cam.grab()
            if frame.image.shape != (self.s["height"], self.s["width"]):
                raise ConfigError(f"the camera gives {frame.image.shape[1]}x{frame.image.shape[0]} frames; "
                                  f"set width and height")
            ctx.record_frame("camera", frame)
            ctx.checkpoint()
        ctx.prompt("take the slip gauge away", action="wet")

    @staticmethod
    def analyze(run) -> dict:
        from capillab.analysis.image.measure import calibrate_gauge
        from capillab.analysis.runfile import read_frames

        settings = run.meta("settings", {}) or {}
        gauge = float(settings.get("gauge", 1e-3))
        frames, times, _ = read_frames(run.path, "camera")
        if len(frames) == 0:
            raise ValueError(f"{run.path}: no frames recorded")
        each = [calibrate_gauge(f, gauge)["pixel_size"] for f in frames]
        mean = calibrate_gauge(frames.mean(axis=0), gauge)
        # the mean frame's pixel size: its own std (the edges' scatter about their lines), not
        # below the frames' scatter over sqrt(n) (each frame's noise is independent)
        spread = float(np.std(each, ddof=1)) / math.sqrt(len(each)) if len(each) > 1 else 0.0
        own = max(mean["pixel_size_std"], spread)
        std, budget = propagate_one("p", [
            Input("p", "the mean frame's edges (their scatter about the lines)" if own == mean["pixel_size_std"]
                  else f"the {len(each)} frames' scatter / sqrt(n)", "A", mean["pixel_size"], own, "scatter"),
            Input("g", "slip gauge length (ISO 3650 grade 1, rectangular)", "B", gauge,
                  GAUGE_TOLERANCE / math.sqrt(3.0),
                  "ISO 3650 grade 1 limit deviation (assumed grade)")],
            lambda x: x["p"] * x["g"] / gauge)
        out = {"pixel_size": mean["pixel_size"], "pixel_size_std": std, "pixel_size_budget": budget,
               "frames": len(frames), "gauge": gauge, "tilt": mean["tilt"],
               "status": run.status, "units": {"pixel_size": "m/px", "pixel_size_std": "m/px", "gauge": "m",
                                                "tilt": "deg"}}
        out["calibration_file"] = str(write_calibration(run, "camera", {"pixel_size": out["pixel_size"],
                                                                       "pixel_size_std": out["pixel_size_std"]}))
        return out

    @staticmethod
    def summary(r):
        return (f"pixel size {r['pixel_size']:.6g} +- {r['pixel_size_std']:.2g} m/px from {r['frames']} frames of the "
                f"{r['gauge'] * 1e3:g} mm gauge\ncalibration file: {r['calibration_file']}")
