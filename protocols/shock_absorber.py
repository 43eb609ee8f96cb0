"""Watch shock-absorber characterization (Lambert 2010, sec. 5.6, figures 5.26-5.33, Table 5.1).

The bench: a pivot on a two-axis flexure (two serial pairs of parallel cantilevered beams,
figure 5.24), its tip deflections along z and x read by two non-contact displacement sensors
(``sensor_z``, ``sensor_x``: Keyence LC-2440s on a buffered input ``daq``, read in blocks, or
any DisplacementSensor such as an LK-G, polled); the shock absorber moved
against the pivot by two Positioners (``stage_z`` axial, ``stage_x`` radial; the Sysmelec robot
of figure 5.26).

- ``calibrate-flexure`` (sec. 5.6.5, figures 5.28-5.29): known masses hung on the z axis, up
  then down; the bench rotated by 90 deg and the same on x. Stiffnesses (Table 5.1), the
  cross-talk on the other laser and the hysteresis (the up/down gap, m). Writes a
  ``[flexure]`` calibration file beside the run file.
- ``shock-absorber`` (sec. 5.6.6, figures 5.30-5.33): per axis, the initial contact is found
  at a small deflection d0 (about 3 um, fig. 5.32's unknown offset a); then load/unload cycles
  of imposed displacement z in small static steps recording the deflection d; a "shock" (a
  large imposed displacement to the setting's stop); the stage backs off and the contact is
  found again: its shift is the recentring error. The analysis builds F = k d against the
  setting displacement z + a - d (analysis/shock_absorber.py).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Literal, overload

import numpy as np

from capillab.analysis import figures
from capillab.analysis import shock_absorber as model
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError, RunFailed
from capillab.daq.settings import Setting
from capillab.daq.units import parse_quantity
from capillab.drivers.interfaces import (
    BufferedInput,
    ChannelDisplacementSensor,
    DisplacementSensor,
    Positioner,
)

from .acquire import blocks
from .base import Protocol, Views
from .calibrations import write_calibration
from .motion import (
    Approach,
    BoundedMove,
    approach_until,
    bounded_move,
    clamped_travel,
    prepare_stage,
    wait_on_target,
)

G = 9.81
AXES = {"axial": ("stage_z", "dz", "stage_z"), "radial": ("stage_x", "dx", "stage_x")}


class Lasers:
    """The two displacement sensors. LC-2440s (ChannelDisplacementSensor) on the ``daq`` input
    are read in blocks; any other DisplacementSensor (an LK-G on its serial link) is polled."""

    def __init__(self, ctx):
        self.sz = ctx.role("sensor_z", DisplacementSensor)
        self.sx = ctx.role("sensor_x", DisplacementSensor)
        self.daq = ctx.role("daq", BufferedInput, required=False)
        self.blocks = (self.daq is not None and isinstance(self.sz, ChannelDisplacementSensor)
                       and isinstance(self.sx, ChannelDisplacementSensor))

    def samples(self, ctx, rate: float, n: int):
        """(times, z, x): ``n`` readings of both sensors."""
        if self.blocks:
            ts, zs, xs = [], [], []
            with blocks(ctx, self.daq, rate, n, n) as it:
                for t, data in it:
                    ts.append(t)
                    zs.append(self.sz.to_displacement(data[self.sz.channel]))
                    xs.append(self.sx.to_displacement(data[self.sx.channel]))
            return np.concatenate(ts), np.concatenate(zs), np.concatenate(xs)
        out = np.empty((3, n))
        for i in range(n):
            out[0, i] = ctx.clock()
            with ctx.reading("sensor_z"):
                out[1, i] = self.sz.read()
            with ctx.reading("sensor_x"):
                out[2, i] = self.sx.read()
        return out[0], out[1], out[2]


@overload
def _read(ctx, lasers: Lasers, rate: float, n: int, zero=..., record: bool = ...,
          spread: Literal[False] = ...) -> tuple[float, float]: ...
@overload
def _read(ctx, lasers: Lasers, rate: float, n: int, zero=..., record: bool = ..., *,
          spread: Literal[True]) -> tuple[float, float, float, float]: ...
def _read(ctx, lasers: Lasers, rate: float, n: int, zero=(0.0, 0.0), record: bool = True, spread: bool = False):
    """One reading of both lasers: ``n`` samples (at ``rate`` on a buffered input), recorded as
    ``dz``/``dx`` (less ``zero``); the means (and, with ``spread``, the samples' standard
    deviations). Unrecorded readings are checked here: NaN or inf fails the run."""
    t, z, x = lasers.samples(ctx, rate, n)
    z, x = z - zero[0], x - zero[1]
    if record:
        ctx.record_block("dz", t, z)
        ctx.record_block("dx", t, x)
    elif not (np.all(np.isfinite(z)) and np.all(np.isfinite(x))):
        raise RunFailed("the displacement sensors: a reading is not a finite number")
    if spread:
        return float(np.mean(z)), float(np.mean(x)), float(np.std(z, ddof=1)), float(np.std(x, ddof=1))
    return float(np.mean(z)), float(np.mean(x))


class CalibrateFlexure(Protocol):
    NAME = "calibrate-flexure"
    VIEWS = Views(figures=figures.calibrate_flexure_figures, headline="stiffness")
    BENCH = "shock-flexure"
    STREAMS = {"dz": "m", "dx": "m"}
    SOURCES = {"dz": "sensor_z", "dx": "sensor_x"}
    ROLES = {"sensor_z": (DisplacementSensor,), "sensor_x": (DisplacementSensor,)}
    OPTIONAL_ROLES = {"daq": (BufferedInput,)}
    SETTINGS = {
        "masses": Setting("0,20g,50g,100g,200g", kind=str, each="kg", ge=0,
                          help="proof masses, comma-separated; hung up then taken off, per axis"),
        "rate": Setting(4000.0, "Hz", gt=0, help="sampling rate of the lasers"),
        "samples": Setting(64, kind=int, ge=2, help="readings averaged per mass"),
        "settle": Setting(0.02, "s", ge=0, help="wait after each mass"),
    }

    def __init__(self, settings):
        super().__init__(settings)
        self.masses = sorted(set(parse_quantity(m, "kg", "settings.masses") for m in settings["masses"].split(",")))

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """At least four different masses, none negative: a slope, two branches and their
        uncertainties."""
        try:
            masses = [parse_quantity(m, "kg", "settings.masses") for m in settings["masses"].split(",")]
        except ConfigError as exc:
            return list(exc.problems)
        if any(m < 0 for m in masses):
            return [f"settings.masses: a mass cannot be negative, got {settings['masses']!r}"]
        if len(set(masses)) < 4:
            return [f"settings.masses: at least four different masses (a slope, two branches and their "
                    f"uncertainties), got {settings['masses']!r}"]
        return []

    def run(self, ctx) -> None:
        lasers = Lasers(ctx)
        sequence = self.masses + self.masses[-2::-1]
        total = 2 * len(sequence)
        i = 0
        for axis, angle in (("z", 0.0), ("x", 90.0)):
            ctx.prompt(f"set the bench so that the flexure's {axis} axis is vertical (rotation {angle:g} deg)",
                       action="rotate_bench", angle=angle)
            ctx.event(EventKind.AXIS, detail=axis, value=angle, units="deg")
            for j, m in enumerate(sequence):
                ctx.progress(i, total, "masses")
                leg = "load" if j < len(self.masses) else "unload"
                ctx.prompt(f"hang {m * 1e3:g} g on the pivot ({axis} axis)", action="hang_mass", mass=m)
                ctx.sleep(self.s["settle"])
                ctx.event(EventKind.MASS, i, f"{axis} {leg}", value=m, units="kg")
                _read(ctx, lasers, self.s["rate"], self.s["samples"])
                ctx.event(EventKind.MASS_END, i)
                i += 1
        ctx.prompt("take the masses off and set the bench back (0 deg)", action="hang_mass", mass=0.0)
        ctx.prompt("bench back to 0 deg", action="rotate_bench", angle=0.0)
        ctx.progress(total, total, "masses")

    @staticmethod
    def analyze(run) -> dict:
        out = model.analyze_flexure_calibration(run)
        values = {k: out[k] for k in model.CALIBRATION_KEYS}
        out["calibration_file"] = str(write_calibration(run, "flexure", values))
        return out

    @staticmethod
    def summary(r):
        return (f"k_z {r['stiffness_z'] / 1e3:.4g} +- {r['stiffness_z_std'] / 1e3:.2g} kN/m, "
                f"k_x {r['stiffness_x'] / 1e3:.4g} +- {r['stiffness_x_std'] / 1e3:.2g} kN/m (Table 5.1: 16.6, 12.1)\n"
                f"cross-talk z->x {100 * r['cross_talk_zx']:.2f} %, x->z {100 * r['cross_talk_xz']:.2f} %; "
                f"hysteresis z {r['hysteresis_z'] * 1e6:.2f} um, x {r['hysteresis_x'] * 1e6:.2f} um\n"
                f"calibration file: {r['calibration_file']}")


def read_calibration(path: str) -> dict:
    """The ``[flexure]`` table of a calibrate-flexure calibration file; ConfigError when it is
    missing or incomplete."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"settings.calibration_file: {path} does not exist (run calibrate-flexure first)")
    try:
        table = tomllib.loads(p.read_text()).get("flexure")
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"settings.calibration_file: {path}: {exc}") from None
    if not isinstance(table, dict):
        raise ConfigError(f"settings.calibration_file: {path} has no [flexure] table (not a calibrate-flexure file)")
    missing = [k for k in model.CALIBRATION_KEYS if k not in table]
    if missing:
        raise ConfigError(f"settings.calibration_file: {path}: [flexure] lacks {', '.join(missing)}")
    bad = [k for k in ("stiffness_z", "stiffness_x") if not float(table[k]) > 0]
    if bad or not all(math.isfinite(float(table[k])) for k in model.CALIBRATION_KEYS):
        raise ConfigError(f"settings.calibration_file: {path}: stiffnesses must be positive and every value finite")
    return {k: float(table[k]) for k in model.CALIBRATION_KEYS}


class ShockAbsorber(Protocol):
    NAME = "shock-absorber"
    #: reanalysis: the laser's resolution enters the budget; the readings averaged per point, as
    #: recorded, divide the scatter
    ANALYSIS_SETTINGS = frozenset({"sensor_resolution"})
    RECORD_SETTINGS = frozenset({"samples"})
    VIEWS = Views(figures=figures.shock_absorber_figures, headline="characteristic")
    BENCH = "shock"
    STREAMS = {"dz": "m", "dx": "m", "stage_z": "m", "stage_x": "m",
               "point_position": "m", "point_dz": "m", "point_dx": "m", "point_dz_std": "m", "point_dx_std": "m"}
    SOURCES = {"dz": "sensor_z", "dx": "sensor_x", "stage_z": "stage_z", "stage_x": "stage_x"}
    ROLES = {"stage_z": (Positioner,), "stage_x": (Positioner,), "sensor_z": (DisplacementSensor,),
             "sensor_x": (DisplacementSensor,)}
    OPTIONAL_ROLES = {"daq": (BufferedInput,)}
    SETTINGS = {
        "calibration_file": Setting("", kind=str, help="calibrate-flexure's calibration file ([flexure])"),
        "stiffness_z": Setting(0.0, "N/m", ge=0,
                               help="nominal k_z, used (and flagged) only without a calibration file"),
        "stiffness_x": Setting(0.0, "N/m", ge=0,
                               help="nominal k_x, used (and flagged) only without a calibration file"),
        "nominal_uncertainty": Setting(0.05, "", gt=0, help="relative uncertainty of a nominal stiffness"),
        "nominal_play_bound": Setting(2e-6, "m", ge=0, help="without a calibration file, the flexure's play "
                                      "is taken as anywhere in [0, bound] (Lambert 2010, fig. 5.28: about 2 um)"),
        "axes": Setting("axial,radial", kind=str, help="directions to characterize, in order"),
        "start_z": Setting(None, "m", help="stage_z position clear of the pivot"),
        "start_x": Setting(None, "m", help="stage_x position clear of the pivot"),
        "approach_range": Setting(200e-6, "m", gt=0, help="longest search for the contact from the start"),
        "approach_speed": Setting(200e-6, "m/s", gt=0, rated_by="stage_z,stage_x",
                                  help="speed of the contact search"),
        "contact_deflection": Setting(3e-6, "m", gt=0, help="d0: the deflection that marks the initial contact"),
        "travel": Setting(45e-6, "m", gt=0, help="largest imposed displacement z of the load/unload cycles"),
        "step": Setting(2e-6, "m", gt=0, help="static step of z"),
        "cycles": Setting(2, kind=int, ge=1, help="load/unload cycles per axis"),
        "shock": Setting(80e-6, "m", gt=0, help="the simulated shock: imposed displacement beyond the contact"),
        "shock_speed": Setting(400e-6, "m/s", gt=0, rated_by="stage_z,stage_x", help="speed of the shock move"),
        "force_limit": Setting(1.5, "N", gt=0,
                               help="interlock: the flexure's deflection never exceeds force_limit / k"),
        "rate": Setting(4000.0, "Hz", gt=0, help="laser sampling rate"),
        "samples": Setting(16, kind=int, ge=2, help="laser samples averaged per static point"),
        "travel_samples": Setting(4, kind=int, ge=1, help="laser samples per reading while moving"),
        "sensor_resolution": Setting(1e-6, "m", gt=0, help="precision of the displacement sensor (seed: about 1 um)"),
        "max_blind_travel": Setting(20e-6, "m", gt=0, help="a move never runs more than this past the last sample"),
        "max_sample_gap": Setting(0.2, "s", gt=0, help="while moving, a stream silent longer trips the watchdog"),
    }

    def __init__(self, settings):
        super().__init__(settings)
        s = settings
        self.axes = [a.strip() for a in s["axes"].split(",") if a.strip()]
        if not self.axes or any(a not in AXES for a in self.axes):
            raise ConfigError(f"setting axes: a comma list of axial and radial, got {s['axes']!r}")
        if s["step"] > s["max_blind_travel"]:
            raise ConfigError("setting step: must not exceed max_blind_travel (each step is one blind move)")
        if s["travel"] < 5 * s["step"]:
            raise ConfigError("setting travel: at least five steps are needed for a characteristic")
        if s["shock"] <= s["travel"]:
            raise ConfigError("setting shock: must exceed travel (the shock goes beyond the cycles)")
        if s["calibration_file"]:
            self.calibration = read_calibration(s["calibration_file"])
            self.calibrated = True
        elif s["stiffness_z"] > 0 and s["stiffness_x"] > 0:
            kz, kx, rel = s["stiffness_z"], s["stiffness_x"], s["nominal_uncertainty"]
            # an uncalibrated play is not zero: uniform over [0, bound] (GUM 4.3.7, rectangular)
            play, play_std = s["nominal_play_bound"] / 2, s["nominal_play_bound"] / math.sqrt(12.0)
            self.calibration = {"stiffness_z": kz, "stiffness_z_std": rel * kz, "stiffness_x": kx,
                                "stiffness_x_std": rel * kx, "cross_talk_zx": 0.0, "cross_talk_xz": 0.0,
                                "hysteresis_z": play, "hysteresis_x": play, "hysteresis_z_std": play_std,
                                "hysteresis_x_std": play_std}
            self.calibrated = False
        else:
            raise ConfigError("settings.calibration_file: no flexure calibration (run calibrate-flexure and give "
                              "--set calibration_file=...), nor nominal stiffness_z and stiffness_x")
        self._move: BoundedMove | None = None
        self._stage = None
        self.zero = (0.0, 0.0)

    # --- pieces ---------------------------------------------------------------------------
    def _sample(self, ctx, stage, stream, n):
        z, x = _read(ctx, self.lasers, self.s["rate"], n, self.zero)
        with ctx.reading(stream):
            p = stage.position()
        ctx.record(stream, ctx.clock(), p)
        return z, x, p

    def _point(self, ctx, stage, stream):
        z, x, sd_z, sd_x = _read(ctx, self.lasers, self.s["rate"], self.s["samples"], self.zero, spread=True)
        with ctx.reading(stream):
            p = stage.position()
        t = ctx.clock()
        ctx.record(stream, t, p)
        ctx.record("point_position", t, p)
        ctx.record("point_dz", t, z)
        ctx.record("point_dx", t, x)
        ctx.record("point_dz_std", t, sd_z)
        ctx.record("point_dx_std", t, sd_x)
        ctx.checkpoint()
        return z, x, p

    def _track(self, move: BoundedMove | None) -> None:
        self._move = move

    def _bounded(self, ctx, stage, stream, target, speed, until=None):
        """A bounded move sampling as it goes (protocols/motion.approach_until; the caller's
        ``ctx.motion`` guards the streams); ``until(d_z, d_x)`` true halts it early, and the
        stop is confirmed before it returns True."""
        n = self.s["travel_samples"]
        how = Approach((), None, role=stream, track=self._track)

        def crossed():
            z, x, p = self._sample(ctx, stage, stream, n)
            if self._move is not None:
                self._move.advance(p)
            return until is not None and until(z, x)

        hit, _ = approach_until(ctx, stage, target, speed, self.s["max_blind_travel"], crossed, how=how)
        return bool(hit)

    def _step_to(self, ctx, stage, target):
        """One static step (at most max_blind_travel, checked with the settings: a single
        segment) and its arrival, with a timeout."""
        stage.move_to(target)
        wait_on_target(ctx, stage, poll=0.002)

    def _go_to_start(self, ctx, stage, stream, target):
        """From wherever the stage is to the start: bounded segments, each stage reading
        recorded on ``stream``, with a timeout."""
        bounded_move(ctx, stage, target, self.s["approach_speed"], self.s["max_blind_travel"],
                     Approach((stream,), stream, role=stream, track=self._track))

    def _contact(self, ctx, axis, stage, stream, start, i_main, leg):
        d0 = self.s["contact_deflection"]
        base = self._point(ctx, stage, stream)[i_main]
        hit = self._bounded(ctx, stage, stream, start + self.s["approach_range"], self.s["approach_speed"],
                            until=lambda z, x: (z, x)[i_main] - base > d0)
        if not hit:
            raise RunFailed(f"{axis}: no contact within {self.s['approach_range'] * 1e6:g} um of the start")
        ctx.event(EventKind.BRANCH, detail=f"{axis} {leg}")
        reading = self._point(ctx, stage, stream)
        ctx.event(EventKind.CONTACT, detail=f"{axis} {leg}", value=reading[2], units="m")
        return reading[2], reading[i_main]

    # --- pause ----------------------------------------------------------------------------
    def hold(self, ctx):
        if self._stage is not None:
            self._stage.halt()

    def resume(self, ctx):
        if self._move is not None and self._stage is not None:
            self._move.start(self._stage.position())

    # --- run ------------------------------------------------------------------------------
    def run(self, ctx) -> None:
        s = self.s
        self.lasers = Lasers(ctx)
        stages = {"axial": ctx.role("stage_z", Positioner), "radial": ctx.role("stage_x", Positioner)}
        cal = self.calibration
        for key in model.CALIBRATION_KEYS:
            ctx.event(EventKind.CALIBRATION, detail=key, value=cal[key])
        if not self.calibrated:
            ctx.event(EventKind.UNCALIBRATED, detail="nominal flexure stiffnesses, no calibration file")
        for axis, stage in stages.items():
            prepare_stage(ctx, stage, f"the {axis} stage", stream=AXES[axis][2])
            start = s["start_z"] if axis == "axial" else s["start_x"]
            lo, hi = stage.limits()
            if not lo <= start <= hi - s["approach_range"] - s["shock"]:
                raise RunFailed(f"{axis}: start {start:.6g} m leaves no room for the approach and the shock "
                                f"within the stage limits [{lo:.6g}, {hi:.6g}] m")
            self._go_to_start(ctx, stage, AXES[axis][2], start)
        ctx.event(EventKind.BASELINE, detail="no contact, no load: the lasers' zero")
        zero = [self._read_raw(ctx) for _ in range(2)]
        self.zero = tuple(np.mean(zero, axis=0))
        ctx.event(EventKind.TARE, detail="sensor_z", value=self.zero[0], units="m")
        ctx.event(EventKind.TARE, detail="sensor_x", value=self.zero[1], units="m")
        ctx.interlocks.add("dz", -s["force_limit"] / cal["stiffness_z"], s["force_limit"] / cal["stiffness_z"],
                           "setting force_limit / k_z")
        ctx.interlocks.add("dx", -s["force_limit"] / cal["stiffness_x"], s["force_limit"] / cal["stiffness_x"],
                           "setting force_limit / k_x")
        total = len(self.axes) * s["cycles"]
        done = 0
        for axis in self.axes:
            stage = stages[axis]
            self._stage = stage
            stream = AXES[axis][2]
            i_main = 0 if axis == "axial" else 1
            start = s["start_z"] if axis == "axial" else s["start_x"]
            with clamped_travel(ctx, stage, start - 1e-6, start + s["approach_range"] + s["shock"] + 1e-6), \
                    ctx.motion("dz", "dx", stream):
                ctx.event(EventKind.BRANCH, detail=f"{axis} approach")
                origin, _ = self._contact(ctx, axis, stage, stream, start, i_main, "contact")
                targets = np.arange(s["step"], s["travel"] + 0.5 * s["step"], s["step"])
                for cycle in range(s["cycles"]):
                    ctx.progress(done, total, "cycles")
                    for leg, path in (("load", targets), ("unload", targets[-2::-1].tolist() + [0.0])):
                        ctx.event(EventKind.BRANCH, cycle, f"{axis} {leg}")
                        for z in path:
                            self._step_to(ctx, stage, origin + float(z))
                            self._point(ctx, stage, stream)
                    done += 1
                ctx.event(EventKind.SHOCK, detail=f"{axis}", value=s["shock"], units="m")
                ctx.event(EventKind.BRANCH, detail=f"{axis} shock")
                self._bounded(ctx, stage, stream, origin + s["shock"], s["shock_speed"])
                self._point(ctx, stage, stream)
                ctx.event(EventKind.BRANCH, detail=f"{axis} retract")
                self._bounded(ctx, stage, stream, start, s["shock_speed"])
                self._contact(ctx, axis, stage, stream, start, i_main, "return")
                ctx.event(EventKind.BRANCH, detail=f"{axis} retract")
                self._bounded(ctx, stage, stream, start, s["shock_speed"])
        ctx.progress(total, total, "cycles")

    def _read_raw(self, ctx):
        return _read(ctx, self.lasers, self.s["rate"], self.s["samples"], record=False)

    @staticmethod
    def analyze(run) -> dict:
        return model.analyze_run(run)

    @staticmethod
    def summary(r):
        lines = [f"{'':8} {'threshold':>14} {'stiffness':>16} {'hysteresis':>14}"]
        for axis in ("axial", "radial"):
            if f"threshold_force_{axis}" in r:
                lines.append(f"{axis:8} {r[f'threshold_force_{axis}'] * 1e3:8.1f} +- "
                             f"{r[f'threshold_force_{axis}_std'] * 1e3:4.1f} mN "
                             f"{r[f'stiffness_{axis}'] / 1e3:7.3g} +- {r[f'stiffness_{axis}_std'] / 1e3:.2g} kN/m "
                             f"{r[f'hysteresis_{axis}'] * 1e3:7.1f} +- {r[f'hysteresis_{axis}_std'] * 1e3:.1f} mN")
        if "recentering_error" in r:
            lines.append(f"recentring error after the shock {r['recentering_error'] * 1e6:.2f} +- "
                         f"{r['recentering_error_std'] * 1e6:.2f} um; "
                         f"contact offset a {r['contact_offset'] * 1e6:.2f} um")
        if not r.get("calibrated", True):
            lines.append("WARNING: nominal flexure stiffnesses (no calibration file)")
        return "\n".join(lines)
