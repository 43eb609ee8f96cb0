"""AFM pull-off force against humidity (Lambert 2010, sec. 5.4 and 4.4.1, figure 4.41): an AFM
tip over mica in an environmental box; for each humidity step the box is brought to the
humidity and held, then N approach/retract cycles: contact is detected from the lever's signal,
and the pull-off force is the deflection jump when the tip snaps off, times the stiffness.

Humidity: with two mass-flow controllers on a dry and a wet air line (roles ``dry_mfc`` and
``wet_mfc``) the protocol sets the mixture for the target, waits until the hygrometer is
stable, and trims the mixture on what it reads; without them (or ``humidity_control =
operator``) it asks the operator to set the humidity and waits for a stable reading. A shut-off
valve on the gas supply (role ``gas_valve``, a normally-closed solenoid) is opened before the
first flow is set, confirmed open, and read back open after each setting and with each humidity
reading while the box fills; the engine closes it with every other output at the end of the
run, after the controllers' setpoints went to their safe flow, so a controller whose line died
still cannot flow. Cycles at other humidities are kept apart (one ``humidity-stable`` event per
step); the temperature is logged with the humidity.

Calibrations, first (``calibrate = true`` and a buffered input on the lever's photodiode):
the sensitivity from the constant-compliance slope of a force curve, the stiffness by the
thermal-noise method (protocols/calibrate_lever.py). Otherwise the lever's own values (its
nominal stiffness with the seed's 0.75-1.40 k_m uncertainty, or a calibration file) are used
and said so in the results.
"""
from __future__ import annotations

import numpy as np

from capillab import clock
from capillab.analysis import figures, nano
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError, RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.interfaces import (
    BufferedInput,
    FlowController,
    HumiditySensor,
    OpticalLever,
    Positioner,
    Valve,
)

from . import calibrate_lever as cl
from .base import Protocol, Views


class AfmPullOff(Protocol):
    NAME = "afm-pull-off"
    #: reanalysis: the lever's sensitivity and thermal stiffness are computed again from the
    #: records
    ANALYSIS_SETTINGS = frozenset({"contact_threshold", "mode_factor", "thermal_nperseg"})
    VIEWS = Views(nexus_plot=("pull_off_force", "humidity"), model_curve=figures.tip_model_curve)
    BENCH = "afm"
    STREAMS = {"lever_signal": "V", "stage_position": "m", "thermal": "V", "humidity": "1", "temperature": "K"}
    SOURCES = {"lever_signal": "lever", "stage_position": "stage", "thermal": "daq", "humidity": "hygrometer",
               "temperature": "hygrometer"}
    ROLES = {"stage": (Positioner,), "lever": (OpticalLever,), "hygrometer": (HumiditySensor,)}
    OPTIONAL_ROLES = {"daq": (BufferedInput,), "dry_mfc": (FlowController,), "wet_mfc": (FlowController,),
                      "gas_valve": (Valve,)}
    SETTINGS = {
        **cl.LEVER_SETTINGS,
        "humidities": Setting("50,67,85", kind=str, each="", ge=0, le=100,
                              help="relative humidity steps, % (comma-separated or start:stop:count)"),
        "cycles": Setting(2, kind=int, ge=1, help="approach/retract cycles per humidity step"),
        "retract_speed": Setting(0.6e-6, "m/s", gt=0, help="retract speed while the tip adheres"),
        "retract_distance": Setting(400e-9, "m", gt=0, help="retract travel from the contact position"),
        "dwell": Setting(0.05, "s", ge=0, help="time held in contact"),
        "jump_threshold": Setting(0.3, "V", gt=0, help="signal rise between two samples that marks the pull-off"),
        "calibrate": Setting(True, kind=bool, help="sensitivity and thermal stiffness before the steps"),
        "humidity_control": Setting("auto", kind=str, choices=("auto", "mfc", "operator"),
                                    help="mfc: set the dry/wet flows; operator: ask; auto: mfc when present"),
        "total_flow": Setting(1.0e-3 / 60.0, "m^3/s", gt=0, help="dry + wet flow into the box"),
        "wet_line_humidity": Setting(0.95, gt=0, le=1, help="humidity of the wet line (fraction), first guess"),
        "dry_line_humidity": Setting(0.0, ge=0, lt=1, help="humidity of the dry line (fraction)"),
        "humidity_tolerance": Setting(0.01, gt=0, le=0.2, help="|RH - target| accepted (fraction)"),
        "stable_time": Setting(30.0, "s", gt=0, help="the reading must stay within half the tolerance this long"),
        "humidity_timeout": Setting(1800.0, "s", gt=0, help="longest wait for a stable humidity"),
        "humidity_trims": Setting(4, kind=int, ge=0, help="corrections of the mixture on the reading"),
        "settle": Setting(10.0, "s", ge=0, help="wait after the humidity is stable"),
    }

    def __init__(self, settings: dict):
        self.s = settings
        self.targets = [v / 100.0 for v in self._humidities(settings["humidities"])]
        if settings["approach_limit"] is not None and settings["approach_start"] is not None \
                and settings["approach_limit"] == settings["approach_start"]:
            raise ConfigError("settings.approach_limit: must differ from approach_start")

    @staticmethod
    def _humidities(text: str) -> list[float]:
        """The humidity steps (%): ``start:stop:count`` or a comma list; at least one."""
        from capillab.daq.units import parse_range

        try:
            values = (parse_range(text, "", "settings.humidities") if ":" in text
                      else [float(x) for x in text.split(",")])
        except ValueError as exc:
            raise ConfigError(f"settings.humidities: {exc}") from None
        if not values:
            raise ConfigError("settings.humidities: give at least one humidity")
        return values

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """The humidity steps readable (their range is the schema's)."""
        try:
            cls._humidities(settings["humidities"])
        except ConfigError as exc:
            return list(exc.problems)
        return []

    # --- humidity -------------------------------------------------------------------------
    def _read_rh(self, ctx, hygrometer):
        with ctx.reading("hygrometer"):
            rh, temp = hygrometer.read_humidity()
        t = ctx.clock()
        ctx.record("humidity", t, rh)
        ctx.record("temperature", t, temp)
        return t, rh

    def _wait_stable(self, ctx, hygrometer, target: float | None, valve=None) -> float | None:
        """Mean RH once the reading stayed within the tolerance for stable_time (and near the
        target when one is given); None on a stable reading off the target. With a supply
        valve, it is read back open with every humidity reading while the box fills."""
        s = self.s
        tol, window = s["humidity_tolerance"], s["stable_time"]
        end = clock.now() + s["humidity_timeout"]
        hist: list[tuple[float, float]] = []
        while clock.now() < end:
            hist.append(self._read_rh(ctx, hygrometer))
            self._check_supply(ctx, valve)
            t_now = hist[-1][0]
            recent = [rh for t, rh in hist if t >= t_now - window]
            if hist[0][0] <= t_now - window and max(recent) - min(recent) <= 0.5 * tol:
                mean = float(np.mean(recent))
                if target is None or abs(mean - target) <= tol:
                    return mean
                if len(hist) > 3 and abs(recent[-1] - recent[0]) < 0.2 * tol:
                    return None         # stable, but not where asked: the caller trims
            ctx.sleep(0.03)
        raise RunFailed(f"humidity not stable within {s['humidity_timeout']:g} s "
                        f"(last {hist[-1][1] * 100:.1f} %RH)" if hist else "no humidity reading")

    @staticmethod
    def _open_supply(ctx, valve) -> None:
        """The gas supply's shut-off valve opened (confirmed by the driver's read-back) before
        any flow is set: closed, no setpoint would reach the box."""
        with ctx.reading("gas_valve"):
            valve.open_valve()
        ctx.event(EventKind.STEP, detail=f"gas supply valve {ctx.instruments.describe('gas_valve')} opened")

    @staticmethod
    def _check_supply(ctx, valve) -> None:
        """The supply valve still reads open (nothing to check without one): a valve that
        closed (its relay module reset, say) leaves the box without gas, and a humidity that
        never comes would only time out."""
        if valve is None:
            return
        with ctx.reading("gas_valve"):
            still_open = valve.is_open()
        if not still_open:
            raise RunFailed(f"the gas supply valve {ctx.instruments.describe('gas_valve')} is closed: "
                            "no flow reaches the box")

    def _set_flows(self, ctx, dry, wet, wet_fraction: float, valve=None) -> None:
        """Both setpoints, then the supply valve read back open."""
        q = self.s["total_flow"]
        wet_fraction = min(max(wet_fraction, 0.0), 1.0)
        with ctx.reading("wet_mfc"):
            wet.set_flow(wet_fraction * q)
        with ctx.reading("dry_mfc"):
            dry.set_flow((1.0 - wet_fraction) * q)
        self._check_supply(ctx, valve)
        ctx.event(EventKind.FLOWS, detail="wet fraction of the total flow", value=wet_fraction, units="1")

    def _humidity_step(self, ctx, step: int, target: float, hygrometer, dry, wet, valve=None) -> float:
        s = self.s
        ctx.event(EventKind.HUMIDITY_SET, step, value=target, units="1")
        if dry is None:
            ctx.prompt(f"set the box humidity to {target * 100:.0f} %RH", action="set_humidity", rh=target)
            rh = self._wait_stable(ctx, hygrometer, None)
        else:
            lo, hi = s["dry_line_humidity"], s["wet_line_humidity"]
            if not lo < target < hi:
                raise RunFailed(f"{target * 100:.0f} %RH lies outside what the lines can mix "
                                f"({lo * 100:.0f}-{hi * 100:.0f} %RH)")
            w = (target - lo) / (hi - lo)
            self._set_flows(ctx, dry, wet, w, valve)
            rh = None
            for _trim in range(s["humidity_trims"] + 1):
                rh = self._wait_stable(ctx, hygrometer, target, valve)
                if rh is not None:
                    break
                _, now = self._read_rh(ctx, hygrometer)
                w += (target - now) / (hi - lo)
                self._set_flows(ctx, dry, wet, w, valve)
            if rh is None:
                rh = self._wait_stable(ctx, hygrometer, None, valve)
                ctx.event(EventKind.HUMIDITY_OFF_TARGET, step, "the mixture could not be trimmed to the target",
                          value=rh, units="1")
        if rh is None:      # without a target _wait_stable returns a reading or raises
            raise RunFailed("no stable humidity reading")
        ctx.sleep(s["settle"])
        ctx.event(EventKind.HUMIDITY_STABLE, step, value=rh, units="1")
        return rh

    # --- one cycle --------------------------------------------------------------------------
    def _cycle(self, ctx, cycle, lever, stage):
        s = self.s
        cl.travel(ctx, s, lever, stage, s["approach_start"])
        base = cl.baseline(ctx, lever, stage, 10)
        ctx.event(EventKind.APPROACH, cycle, value=base, units="V")
        contact = cl.approach(ctx, s, lever, stage, s["contact_threshold"], base)
        ctx.event(EventKind.CONTACT, cycle, value=contact, units="m")
        end = ctx.clock() + s["dwell"]
        while ctx.clock() < end:
            cl.sample(ctx, lever, stage)
        ctx.event(EventKind.RETRACT, cycle)
        pulled, last = self._retract(ctx, cycle, lever, stage, contact, base)
        if not pulled:
            ctx.event(EventKind.NO_RUPTURE, cycle, "no pull-off seen on the retract", value=last, units="V")
        ctx.event(EventKind.RETRACTED, cycle)

    def _retract(self, ctx, cycle, lever, stage, contact: float, base: float) -> tuple[bool, float | None]:
        """Back ``retract_distance`` from the contact, every leg in bounded segments with a
        timeout (calibrate_lever.move_until): at travel speed until the compression is released
        (the signal falls below the free level: the tip adheres), at ``retract_speed`` until
        the signal jumps by ``jump_threshold`` between two samples (the pull-off), then at
        travel speed to the end. Each change of speed is a halt whose stop is confirmed before
        the next leg starts from a position read at rest. (whether it pulled off, the last signal)."""
        s = self.s
        direction = 1.0 if s["approach_limit"] > s["approach_start"] else -1.0
        target = contact - direction * s["retract_distance"]
        adhered, last, _ = cl.move_until(ctx, s, lever, stage, target, s["travel_speed"], lambda v: v < base)
        # a move that stopped on the signal has read it, so last is None only when it did not
        if not adhered or last is None:
            return False, last
        prev = {"v": last}

        def jumped(v: float) -> bool:
            rise, prev["v"] = v - prev["v"], v
            if rise > s["jump_threshold"]:
                ctx.event(EventKind.PULL_OFF, cycle, value=rise, units="V")
                return True
            return False

        pulled, last, _ = cl.move_until(ctx, s, lever, stage, target, s["retract_speed"], jumped)
        if pulled:
            cl.travel(ctx, s, lever, stage, target)
        return pulled, last

    # --- the sequence ---------------------------------------------------------------------
    def run(self, ctx) -> None:
        s = self.s
        stage = ctx.role("stage", Positioner)
        lever = ctx.role("lever", OpticalLever)
        hygrometer = ctx.role("hygrometer", HumiditySensor)
        daq = ctx.role("daq", BufferedInput, required=False)
        dry = ctx.role("dry_mfc", FlowController, required=False)
        wet = ctx.role("wet_mfc", FlowController, required=False)
        mode = s["humidity_control"]
        if mode == "mfc" and (dry is None or wet is None):
            raise RunFailed("humidity_control = mfc needs both roles dry_mfc and wet_mfc")
        if mode == "operator" or dry is None or wet is None:
            dry = wet = None
        valve = ctx.role("gas_valve", Valve, required=False) if dry is not None else None
        cl.start(ctx, s, stage, lever)
        self._read_rh(ctx, hygrometer)
        if s["calibrate"]:
            if daq is None:
                ctx.event(EventKind.STEP, detail="no buffered input: the thermal calibration is skipped")
            else:
                cl.thermal_record(ctx, s, daq, lever)
            self._read_rh(ctx, hygrometer)
            cl.force_curve(ctx, s, lever, stage)
        if valve is not None:
            self._open_supply(ctx, valve)
        cycle = 0
        total = len(self.targets) * s["cycles"]
        for step, target in enumerate(self.targets):
            self._humidity_step(ctx, step, target, hygrometer, dry, wet, valve)
            for _ in range(s["cycles"]):
                ctx.progress(cycle, total, "cycles")
                self._read_rh(ctx, hygrometer)
                self._cycle(ctx, cycle, lever, stage)
                cycle += 1
            self._read_rh(ctx, hygrometer)
        ctx.progress(total, total, "cycles")
        cl.travel(ctx, s, lever, stage, s["approach_start"])

    @staticmethod
    def analyze(run) -> dict:
        return nano.analyze_run(run)

    @staticmethod
    def summary(r) -> str:
        lines = [f"stiffness {r['cantilever_stiffness']:.4g} +- {r['cantilever_stiffness_std']:.2g} N/m "
                 f"({r['stiffness_source']}), sensitivity {r['deflection_sensitivity']:.4g} V/m "
                 f"({r['sensitivity_source']})",
                 f"{'RH %':>6} {'pull-off nN':>12} {'std':>6} {'n':>3}"]
        for h, f, sd, n in zip(r["humidity"], r["pull_off_force"], r["pull_off_force_std"], r["cycles_per_step"]):
            lines.append(f"{h * 100:6.1f} {f * 1e9:12.2f} {sd * 1e9:6.2f} {n:3d}")
        if "slope" in r:
            lines.append(f"slope {r['slope'] * 1e7:.3f} +- {r['slope_std'] * 1e7:.3f} nN/%"
                         + (f" (model {r['model_slope'] * 1e7:.3f} nN/%)" if "model_slope" in r else ""))
        return "\n".join(lines)


PROTOCOL = AfmPullOff
