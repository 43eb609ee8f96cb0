"""calibrate-force-sensor: the FemtoTools FT-S270's own resonance and damping ratio from dry
force steps (no liquid between the pads). The constructor gives the resonance only as "about
6400 Hz" and no damping ratio (Lambert 2010, sec. 5.2.2, beside figure 5.10; the FemtoTools
datasheet itself is not in the public material at hand); the harmonic analysis divides the
sensor's response out of every transfer function, and its damping ratio moves the fitted mass
strongly (issue 13: zeta 0 or 0.2 instead of the true one moves m by +24 % / -73 %).

Procedure: tare; one continuous record at ``rate``; every ``period`` the operator loads the
tip with ``force`` and releases it after ``hold`` (action ``pluck``). Analysis:
analysis/sensor_dynamics.py (second-order step response fitted to every edge by scipy). Static
loads (issue 13, the sensitivity): then the operator hangs proof masses on the tip
one after the other (action ``hang_mass``); after ``settle`` the force is recorded for
``load_time`` per mass (stream ``load``, in the driver's N, i.e. through the certificate's
sensitivity). The read force against the masses' weight m g is a line whose slope is
``s_true / s_driver``: the sensitivity (V/N) is the driver's times the slope, its std the
fit's with the masses' tolerance. Masses: class E2 (OIML R 111-1:2004, Table 1, maximum
permissible errors, as tabulated by KERN, en.kern-lab.com/dakksdkd/weights/oiml: 1-5 mg
+-0.006 mg, 10 mg +-0.008 mg, 20 mg +-0.010 mg, 50 mg +-0.012 mg, 100 mg +-0.016 mg,
200 mg +-0.020 mg), taken as uniform (sd = MPE / sqrt 3; the simulated masses are exact);
g = 9.81 m/s^2 (the local g is not known here; ASSUMPTION, as in
calibrate-beam). The masses stay below half the 2 mN range (the step when a mass is hung
overshoots).

The result goes into the run file and into ``<run>.calibration.toml``, table
``[force_sensor]`` (resonance, resonance_std, damping_ratio, damping_ratio_std, sensitivity,
sensitivity_std), which the ``ft-s270`` driver (``calibration_file``) and the harmonic
analysis take.
"""
from __future__ import annotations

import numpy as np

from capillab import clock
from capillab.analysis import figures, lateral_fit, sensor_dynamics
from capillab.analysis.budget import Input, propagate
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError, RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.interfaces import BufferedInput, ChannelForceSensor, Tareable

from .acquire import blocks, guarded_force
from .base import Protocol, Views
from .calibrations import _event_number, write_calibration

G = 9.81

#: OIML R 111-1:2004 Table 1, class E2 maximum permissible errors (kg) by nominal mass (kg), as
#: tabulated by KERN (en.kern-lab.com/dakksdkd/weights/oiml)
E2_MPE = {1e-6: 0.006e-6, 2e-6: 0.006e-6, 5e-6: 0.006e-6, 10e-6: 0.008e-6, 20e-6: 0.010e-6,
          50e-6: 0.012e-6, 100e-6: 0.016e-6, 200e-6: 0.020e-6}


def mass_tolerance(mass: float) -> float:
    """The class-E2 MPE of the smallest listed weight at least ``mass`` (0 for no mass)."""
    if mass <= 0:
        return 0.0
    for nominal in sorted(E2_MPE):
        if mass <= nominal * (1 + 1e-9):
            return E2_MPE[nominal]
    return E2_MPE[max(E2_MPE)] * mass / max(E2_MPE)


class CalibrateForceSensor(Protocol):
    NAME = "calibrate-force-sensor"
    #: reanalysis: the step force applied sets the edge detector's threshold (30 % of the step)
    RECORD_SETTINGS = frozenset({"force"})
    VIEWS = Views(figures=figures.calibrate_force_sensor_figures, headline="sensitivity")
    BENCH = "force-sensor"
    STREAMS = {"force": "N", "load": "N"}
    ROLES = {"daq": (BufferedInput,), "force": (ChannelForceSensor,)}
    SETTINGS = {
        "force": Setting(0.5e-3, "N", gt=0, help="step force on the tip (its overshoot must stay below "
                                                 "the trip level: at most about half the range)"),
        "steps": Setting(8, kind=int, ge=2, help="load-and-release cycles (two edges each)"),
        "hold": Setting(20e-3, "s", gt=0, help="time the load is held"),
        "period": Setting(50e-3, "s", gt=0, help="time between the loads"),
        "rate": Setting(500e3, "Hz", gt=0, help="sampling rate (>= 50 x the resonance keeps the "
                                               "sampled ring-down faithful)"),
        "masses": Setting("0,10mg,20mg,50mg,100mg,0", kind=str, each="kg", ge=0,
                          help="proof masses hung on the tip for the sensitivity (class E2), at least two"),
        "settle": Setting(10e-3, "s", ge=0, help="wait after hanging each mass"),
        "load_time": Setting(20e-3, "s", gt=0, help="record per mass"),
        "load_rate": Setting(50e3, "Hz", gt=0, help="sampling rate under the static loads"),
    }

    def __init__(self, settings):
        self.s = settings
        self.masses = self._masses(settings)

    @staticmethod
    def _masses(settings: dict) -> list[float]:
        from capillab.daq.units import parse_quantity

        text = str(settings["masses"]).strip()
        return [parse_quantity(m, "kg", "settings.masses") for m in text.split(",")] if text else []

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """The load held for less than its period; at least two masses for the static slope."""
        problems = []
        if settings["hold"] >= settings["period"]:
            problems.append(f"settings.hold: must be shorter than period ({settings['period']:g} s), got "
                            f"{settings['hold']:g} s")
        try:
            if len(cls._masses(settings)) < 2:
                problems.append(f"settings.masses: at least two masses, got {settings['masses']!r}")
        except ConfigError as exc:
            problems += exc.problems
        return problems

    def streams(self):
        return dict(self.STREAMS)

    def run(self, ctx) -> None:
        daq = ctx.role("daq", BufferedInput)
        force = ctx.role("force", ChannelForceSensor)
        ctx.prompt("dry pads: no liquid on the force sensor's tip", action="dry")
        if isinstance(force, Tareable):
            force.tare()
        rate, period, hold = self.s["rate"], self.s["period"], self.s["hold"]
        n_steps = self.s["steps"]
        # an upper bound; the record ends once the last release has rung down
        total = int(round(rate * period * (2 * n_steps + 4)))
        block = max(1, int(round(rate * period / 2)))
        ctx.event(EventKind.STEP, detail=f"{n_steps} steps of {self.s['force'] * 1e3:g} mN at {rate:g} S/s")
        done, next_at, end_at = 0, None, None
        with blocks(ctx, daq, rate, total, block) as it:
            for count, (t, data) in enumerate(it):
                F = guarded_force(ctx, force, data)
                ctx.record_block("force", t, F)
                if end_at is not None and t[-1] >= end_at:
                    break
                # a load after every second block, a quarter period ahead and never sooner than
                # a period after the last one: a reader behind the input (a loaded host) reads
                # blocks faster than real time and must not pile the loads up
                if count % 2 == 0 and done < n_steps:
                    now = clock.now()
                    at = max(now + 0.25 * period, next_at or 0.0)
                    ctx.event(EventKind.PLUCK, done, "load and release", value=self.s["force"], units="N")
                    ctx.prompt(f"load the tip with {self.s['force'] * 1e3:g} mN and release it",
                               action="pluck", force=self.s["force"], hold=hold, delay=at - now)
                    next_at = at + period
                    done += 1
                    ctx.progress(done, n_steps, "steps")
                    if done == n_steps:
                        end_at = ctx.run_time(at + hold + (period - hold))
        if end_at is None or t[-1] < end_at:
            raise RunFailed(f"the record ended before the last release had rung down ({done} of {n_steps} steps)")
        self._static_loads(ctx, daq, force)

    def _static_loads(self, ctx, daq, force) -> None:
        rate = self.s["load_rate"]
        n = max(1, int(round(rate * self.s["load_time"])))
        for i, m in enumerate(self.masses):
            ctx.prompt(f"hang the {m * 1e6:g} mg proof mass on the tip", action="hang_mass", mass=m)
            ctx.sleep(self.s["settle"])
            ctx.event(EventKind.MASS, i, "proof mass hung", value=m, units="kg")
            with blocks(ctx, daq, rate, n, n) as it:
                for t, data in it:
                    F = guarded_force(ctx, force, data)
                    ctx.record_block("load", t, F)
            ctx.event(EventKind.MASS_END, i)
        if self.masses:
            ctx.prompt("take the proof mass off the tip", action="hang_mass", mass=0.0)

    @staticmethod
    def analyze(run) -> dict:
        s = run.streams["force"]
        if len(s.time) == 0:
            raise ValueError(f"{run.path}: stream 'force' is empty")
        sensor = (run.meta("instruments", {}) or {}).get("force", {}) or {}
        settings = run.meta("settings", {}) or {}
        f_nom = float(sensor.get("resonance") or 6400.0)
        z_nom = float(sensor.get("damping_ratio") or 0.05)
        step = float(settings.get("force") or np.ptp(s.value))
        r = sensor_dynamics.identify(s.time, s.value, f_nom, z_nom, threshold=0.3 * step)
        out = {"resonance": r["resonance"], "resonance_std": r["resonance_std"],
               "resonance_budget": r["resonance_budget"], "damping_ratio_budget": r["damping_ratio_budget"],
               "damping_ratio": r["damping_ratio"], "damping_ratio_std": r["damping_ratio_std"],
               "edges": r["edges"], "nominal_resonance": f_nom, "nominal_damping_ratio": z_nom,
               "edge_resonance": [e["resonance"] for e in r["fits"]],
               "edge_damping_ratio": [e["damping_ratio"] for e in r["fits"]],
               "rms_residual": float(np.mean([e["rms_residual"] for e in r["fits"]])),
               "status": run.status,
               "units": {"resonance": "Hz", "resonance_std": "Hz", "nominal_resonance": "Hz",
                         "edge_resonance": "Hz", "rms_residual": "N", "damping_ratio": "",
                         "damping_ratio_std": ""}}
        values = {"resonance": r["resonance"], "resonance_std": r["resonance_std"],
                  "damping_ratio": r["damping_ratio"], "damping_ratio_std": r["damping_ratio_std"]}
        static = CalibrateForceSensor.sensitivity(run, sensor)
        if static:
            out.update(static)
            out["units"].update({"sensitivity": "V/N", "sensitivity_std": "V/N", "sensitivity_driver": "V/N",
                                 "masses": "kg", "load_force": "N"})
            values.update({"sensitivity": static["sensitivity"], "sensitivity_std": static["sensitivity_std"]})
        out["calibration_file"] = str(write_calibration(run, "force_sensor", values))
        return out

    @staticmethod
    def sensitivity(run, sensor: dict) -> dict:
        """The sensitivity (V/N) from the static loads: {} if none were recorded."""
        s = run.streams.get("load")
        if s is None or len(s.time) == 0:
            return {}
        ends = {e.cycle: e.time for e in run.events if e.kind == "mass-end"}
        masses, read = [], []
        for e in run.events:
            if e.kind == "mass":
                m = (s.time >= e.time) & (s.time <= ends.get(e.cycle, s.time[-1]))
                if m.sum() < 3:
                    continue
                masses.append(_event_number(e))
                read.append(float(np.mean(s.value[m])))
        if len(masses) < 2:
            return {}
        weight = np.array(masses) * G
        fit = lateral_fit.line_fit(weight, np.array(read))
        a = fit["slope"]
        # the masses' tolerance: the slope moves by each weight's relative error, at most
        rel = [mass_tolerance(m) / np.sqrt(3) / m for m in masses if m > 0]
        s_driver = float(sensor.get("sensitivity") or 0.0)
        if not s_driver > 0:
            raise ValueError(f"{run.path}: the force sensor's sensitivity is not in the run's instrument identity")
        # the readings are forces through the certificate's sensitivity: the true one is that
        # times the slope of reading against weight (the certificate's own figure cancels)
        inputs = [Input("a", "slope of reading against weight (fit)", "A", a, fit["slope_std"], "scatter"),
                  Input("m", "proof masses (OIML R 111 class tolerance, rectangular)", "B", 1.0,
                        float(np.sqrt(np.mean(np.square(rel)))) if rel else 0.0, "OIML R 111-1 MPE")]
        value, std, budget = propagate(inputs, lambda x: {"s": s_driver * x["a"] / x["m"]})["s"]
        return {"sensitivity": value, "sensitivity_std": std, "sensitivity_budget": budget,
                "sensitivity_driver": s_driver, "masses": masses, "load_force": read}

    @staticmethod
    def summary(r):
        return (f"force sensor resonance {r['resonance']:.5g} +- {r['resonance_std']:.2g} Hz, damping ratio "
                f"{r['damping_ratio']:.4g} +- {r['damping_ratio_std']:.2g} from {r['edges']} edges (nominal "
                f"{r['nominal_resonance']:g} Hz, {r['nominal_damping_ratio']:g})\n"
                + (f"sensitivity {r['sensitivity']:.6g} +- {r['sensitivity_std']:.2g} V/N from {len(r['masses'])} "
                   f"static loads (certificate {r['sensitivity_driver']:g} V/N)\n" if "sensitivity" in r else "")
                + f"calibration file: {r['calibration_file']}")


PROTOCOL = CalibrateForceSensor
