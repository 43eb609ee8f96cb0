"""Calibrate an AFM cantilever on its optical lever (Lambert 2010, sec. 5.4):

- the sensitivity (V/m) from the constant-compliance part of a force curve on a hard substrate:
  in contact the tip follows the substrate, so the lever signal's slope against the stage
  position is the sensitivity;
- the stiffness by the thermal-noise method (Hutter & Bechhoefer, Rev. Sci. Instrum. 64 (1993)
  1868): a record of the free lever's signal, whose thermal peak is fitted by
  analysis.nano.fit_thermal_peak; k = chi k_B T / <x*^2> with chi = 0.817 for the first mode
  read by a statically calibrated optical lever (Butt & Jaschke, Nanotechnology 6 (1995) 1).

The temperature is the hygrometer's when the bench has one, else the ``temperature`` setting.
Results go into the run file and into ``<run>.calibration.toml`` ([lever] sensitivity,
stiffness, stiffness_std), which an ``optical-lever`` instrument takes as ``calibration_file``.
The helpers here (``start``, ``sample``, ``approach``, ``thermal_record``, ``force_curve``) are shared
with protocols/nano_pull_off.py.
"""
from __future__ import annotations

import numpy as np

from capillab.analysis import figures, nano
from capillab.analysis.errors import ModelError
from capillab.analysis.events import EventKind
from capillab.daq.errors import RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.interfaces import BufferedInput, HumiditySensor, OpticalLever, Positioner

from .acquire import blocks
from .base import Protocol, Views
from .calibrations import write_calibration
from .motion import Approach, BoundedMove, approach_until, bounded_move, prepare_stage

LEVER_SETTINGS = {
    "approach_start": Setting(None, "m", help="stage position with the tip well clear of the substrate"),
    "approach_limit": Setting(None, "m", help="the stage never goes past this position towards the tip"),
    "approach_speed": Setting(4e-6, "m/s", gt=0, help="approach speed"),
    "curve_speed": Setting(2e-6, "m/s", gt=0, help="approach speed of the calibration force curve"),
    "travel_speed": Setting(10e-6, "m/s", gt=0, help="speed of the moves between curves"),
    "contact_threshold": Setting(0.3, "V", gt=0, help="lever-signal rise over the free level that marks contact"),
    "curve_push": Setting(2.5, "V", gt=0, help="signal rise at which the calibration force curve turns back"),
    "thermal_rate": Setting(1e5, "Hz", gt=0, help="sampling rate of the thermal record"),
    "thermal_time": Setting(0.4, "s", gt=0, help="length of the thermal record"),
    "thermal_nperseg": Setting(2048, kind=int, ge=64, help="Welch segment length of the thermal spectrum"),
    "mode_factor": Setting(nano.LEVER_MODE_FACTOR, gt=0, help="chi of k = chi k_B T / <x*^2> (Butt & Jaschke 1995)"),
    "temperature": Setting(293.15, "K", gt=0, help="temperature when the bench has no hygrometer"),
    "signal_limit": Setting(9.5, "V", gt=0, help="interlock: stop beyond this lever signal (photodiode range)"),
    "max_blind_travel": Setting(100e-9, "m", gt=0, help="a move never runs more than this past the last sample"),
    "max_sample_gap": Setting(0.3, "s", gt=0, help="while moving, a stream silent for longer trips the watchdog"),
}


def sample(ctx, lever, stage, move: BoundedMove | None = None, times: list | None = None) -> tuple[float, float]:
    """One lever signal (V) and one stage position (m), recorded; their run times are appended
    to ``times`` when given."""
    with ctx.reading("lever"):
        v = lever.read_signal()
    t_v = ctx.clock()
    ctx.record("lever_signal", t_v, v)
    with ctx.reading("stage"):
        p = stage.position()
    t_p = ctx.clock()
    ctx.record("stage_position", t_p, p)
    if times is not None:
        times.append((t_v, t_p))
    if move is not None:
        move.advance(p)
    ctx.checkpoint()
    return v, p


class _Watch:
    """The lever benches' moves: guarded on the lever and stage streams, each loop a lever and
    a stage sample (``sample``) that extends the move in progress (protocols/motion.py)."""

    def __init__(self):
        self.move: BoundedMove | None = None

    def track(self, move: BoundedMove | None) -> None:
        self.move = move

    def how(self) -> Approach:
        return Approach(("lever_signal", "stage_position"), None, track=self.track)


def travel(ctx, s, lever, stage, target, speed=None) -> None:
    w = _Watch()
    bounded_move(ctx, stage, target, speed or s["travel_speed"], s["max_blind_travel"], w.how(),
                 lambda: sample(ctx, lever, stage, w.move))


def baseline(ctx, lever, stage, n: int = 20) -> float:
    return float(np.median([sample(ctx, lever, stage)[0] for _ in range(n)]))


def move_until(ctx, s, lever, stage, target, speed, when) -> tuple[bool, float | None, float]:
    """To ``target`` at ``speed`` in bounded segments with a timeout (protocols/motion.
    approach_until), each loop a lever and a stage sample; the stage halts at the first signal
    ``v`` for which ``when(v)`` is true. Returns (whether it did, the last signal, the position
    read after the stop is confirmed or on arrival)."""
    w = _Watch()
    last: dict[str, float | None] = {"v": None}      # the last signal, None until one is read

    def crossed():
        last["v"], _ = sample(ctx, lever, stage, w.move)
        return bool(when(last["v"]))

    hit, p = approach_until(ctx, stage, target, speed, s["max_blind_travel"], crossed, how=w.how())
    return bool(hit), last["v"], p


def approach(ctx, s, lever, stage, rise: float, base: float) -> float:
    """Approach until the signal rises ``rise`` over ``base``; the stage position once the
    halt is confirmed."""
    hit, v, p = move_until(ctx, s, lever, stage, s["approach_limit"], s["approach_speed"],
                           lambda v: v > base + rise)
    if not hit:
        raise RunFailed(f"no contact up to the approach limit {s['approach_limit']:.7g} m "
                        f"(signal {v:.3g} V, free level {base:.3g} V)")
    return p


def start(ctx, s, stage, lever) -> None:
    """The lever benches' start (calibrate-lever, afm-pull-off): the interlocks, the stage
    prepared (the approach positions within its limits), the lever's nominal values logged, the
    move to the approach start."""
    ctx.interlocks.add("lever_signal", -s["signal_limit"], s["signal_limit"], "setting signal_limit")
    prepare_stage(ctx, stage, positions={k: s[k] for k in ("approach_start", "approach_limit")},
                  stream="stage_position")
    record_nominal(ctx, lever)
    ctx.event(EventKind.STEP, detail="moving to the approach start")
    travel(ctx, s, lever, stage, s["approach_start"])


def read_temperature(ctx, s, hygrometer) -> float:
    if hygrometer is None:
        return s["temperature"]
    with ctx.reading("hygrometer"):
        rh, temp = hygrometer.read_humidity()
    t = ctx.clock()
    ctx.record("humidity", t, rh)
    ctx.record("temperature", t, temp)
    return temp


def thermal_record(ctx, s, daq, lever) -> None:
    """The free lever's signal at ``thermal_rate`` for ``thermal_time`` (stream ``thermal``)."""
    rate = s["thermal_rate"]
    total = int(round(rate * s["thermal_time"]))
    ctx.event(EventKind.THERMAL_RECORD, detail="free lever, thermal noise", value=rate, units="Hz")
    with blocks(ctx, daq, rate, total, max(256, int(rate / 20))) as it:
        for t, data in it:
            ctx.record_block("thermal", t, lever.signal(data[lever.diff_channel], data[lever.sum_channel]))
    ctx.event(EventKind.THERMAL_RECORD_END)


def force_curve(ctx, s, lever, stage) -> dict:
    """One approach on the hard substrate to ``curve_push`` and back; the constant-compliance
    sensitivity, given to the lever at once."""
    travel(ctx, s, lever, stage, s["approach_start"])
    base = baseline(ctx, lever, stage)
    ctx.event(EventKind.FORCE_CURVE, detail="constant-compliance calibration")
    t0 = ctx.clock()
    positions, signals, times = [], [], []
    w = _Watch()

    def crossed():
        v, p = sample(ctx, lever, stage, w.move, times)
        positions.append(p)
        signals.append(v)
        return v > base + s["curve_push"]

    hit, _ = approach_until(ctx, stage, s["approach_limit"], s["curve_speed"], s["max_blind_travel"],
                            crossed, how=w.how())
    if not hit:
        raise RunFailed("force curve: the signal never rose by curve_push before the approach limit")
    ctx.event(EventKind.FORCE_CURVE_END, value=ctx.clock() - t0, units="s")
    # the stage was read after the lever, a variable time later on a loaded machine: pair each
    # signal with the stage position interpolated at the signal's own time (a random skew is
    # an error in x, which biases a least-squares slope low)
    t_v, t_p = np.array(times).T
    at_signal = np.interp(t_v, t_p, positions)
    fit = contact_fit(at_signal[:-1], signals[:-1], s["contact_threshold"])
    lever.calibrate(sensitivity=fit["sensitivity"], source="constant compliance (this run)")
    ctx.event(EventKind.SENSITIVITY, detail="constant-compliance slope", value=fit["sensitivity"], units="V/m")
    travel(ctx, s, lever, stage, s["approach_start"])
    return fit


def contact_fit(positions, signals, threshold: float) -> dict:
    """The constant-compliance slope of a measured force curve (analysis.nano.contact_slope);
    a curve the fit cannot use (too few samples on a loaded machine, no contact part) fails
    the run naming the curve, as any bad measurement does, never as an internal error."""
    try:
        return nano.contact_slope(positions, signals, threshold)
    except ModelError as exc:
        raise RunFailed(f"force curve: {exc} ({len(signals)} samples)") from None


def record_nominal(ctx, lever) -> None:
    ctx.event(EventKind.SENSITIVITY_NOMINAL, value=lever.sensitivity, units="V/m")
    ctx.event(EventKind.STIFFNESS_NOMINAL, value=lever.stiffness, units="N/m")
    ctx.event(EventKind.STIFFNESS_NOMINAL_STD, value=lever.stiffness_std, units="N/m")


class CalibrateLever(Protocol):
    NAME = "calibrate-lever"
    #: reanalysis: the lever's sensitivity and thermal stiffness are computed again from the
    #: records
    ANALYSIS_SETTINGS = frozenset({"contact_threshold", "mode_factor", "thermal_nperseg"})
    VIEWS = Views(figures=figures.calibrate_lever_figures, headline="thermal")
    BENCH = "afm"
    STREAMS = {"lever_signal": "V", "stage_position": "m", "thermal": "V", "humidity": "1", "temperature": "K"}
    SOURCES = {"lever_signal": "lever", "stage_position": "stage", "thermal": "daq", "humidity": "hygrometer",
               "temperature": "hygrometer"}
    ROLES = {"stage": (Positioner,), "lever": (OpticalLever,), "daq": (BufferedInput,)}
    OPTIONAL_ROLES = {"hygrometer": (HumiditySensor,)}
    # the afm bench's [protocol] table also carries afm-pull-off's humidity settings
    SETTINGS = {**LEVER_SETTINGS, **{k: Setting(d, u, help="(afm-pull-off's setting, unused here)")
                                     for k, d, u in (("wet_line_humidity", 0.95, ""), ("stable_time", 30.0, "s"),
                                                     ("settle", 10.0, "s"), ("humidity_timeout", 1800.0, "s"))}}

    def run(self, ctx) -> None:
        s = self.s
        stage = ctx.role("stage", Positioner)
        lever = ctx.role("lever", OpticalLever)
        daq = ctx.role("daq", BufferedInput)
        hygrometer = ctx.role("hygrometer", HumiditySensor, required=False)
        start(ctx, s, stage, lever)
        read_temperature(ctx, s, hygrometer)
        thermal_record(ctx, s, daq, lever)
        read_temperature(ctx, s, hygrometer)
        force_curve(ctx, s, lever, stage)

    @staticmethod
    def analyze(run) -> dict:
        out = nano.analyze_run(run)
        keep = ("status", "cantilever_stiffness", "cantilever_stiffness_std", "deflection_sensitivity",
                "deflection_sensitivity_std", "stiffness_source", "sensitivity_source", "temperature",
                "thermal_resonance", "thermal_quality", "cantilever_stiffness_budget", "deflection_sensitivity_budget")
        result = {k: out[k] for k in keep if k in out}
        result["units"] = {"cantilever_stiffness": "N/m", "deflection_sensitivity": "V/m", "temperature": "K",
                           "thermal_resonance": "Hz"}
        if result.get("stiffness_source") == "thermal noise":
            result["calibration_file"] = str(write_calibration(run, "lever", {
                "sensitivity": result["deflection_sensitivity"], "stiffness": result["cantilever_stiffness"],
                "stiffness_std": result["cantilever_stiffness_std"]}))
        return result

    @staticmethod
    def summary(r) -> str:
        return (f"sensitivity {r['deflection_sensitivity']:.5g} V/m ({r['sensitivity_source']}), stiffness "
                f"{r['cantilever_stiffness']:.4g} +- {r['cantilever_stiffness_std']:.2g} N/m ({r['stiffness_source']})")
