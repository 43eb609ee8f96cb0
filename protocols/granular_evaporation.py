"""A slope of partially wet grains drying on a balance, filmed from the side (Lambert 2010,
sec. 6.8.2, fig. 6.40: "Evaporation can be measured by tracking the weight decrease to water
evaporation during the process"; W the mass ratio of water over the grains, from 1.24 % to
0.7 %).

Steps: the empty tray on the pan, tared; the operator pours the dry grains (weighed: the
grains' mass); adds the water, mixes and shapes the slope (weighed: the water's mass and W0;
the drying starts at that step, the ``wetting`` event); then for ``duration`` the balance is
read every ``mass_interval`` (its stable weight, MT-SICS ``S``) and a frame is taken every
``frame_interval``: each frame's slope angle (image mode ``slope``) is recorded with its std
and compared with the previous good frame; a layer that fell between them is a
``slope-failure`` event at once. The analysis (analysis.granular) fits the drying curve, the
angle against W and the failures again from the file.

Safety: nothing moves and nothing is driven; an overloaded or underloaded balance fails the
run (the tray is not where it should be); a weight that does not settle is an event and the
reading is skipped.
"""
from __future__ import annotations

import math

from capillab import clock
from capillab.analysis import figures, granular
from capillab.analysis.events import EventKind
from capillab.analysis.image.slope import SlopeError, measure_slope, slope_change
from capillab.daq.errors import RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.errors import CommandRejected, OutOfRange
from capillab.drivers.interfaces import Balance, Camera, Tareable

from .base import Protocol, Views, camera_frame_size


class GranularEvaporation(Protocol):
    NAME = "granular-evaporation"
    #: reanalysis: the balance's drift budgeted on the drying curve
    ANALYSIS_SETTINGS = frozenset({"balance_drift_std"})
    VIEWS = Views(figures=figures.granular_figures, headline="drying")
    BENCH = "granular-evaporation"
    SETTINGS = {
        "grain_mass": Setting(0.2, "kg", gt=0, le=0.5, help="dry grains to pour into the tray (the balance "
                                                            "weighs what was poured)"),
        "water_content": Setting(0.0124, "", gt=0, le=0.05, help="initial W = water / grains (pendular: "
                                                                  "at most 5 %; the seed's 1.24 %)"),
        "duration": Setting(86400.0, "s", gt=0, le=14 * 86400, help="drying time logged after wetting"),
        "mass_interval": Setting(60.0, "s", ge=1, le=3600, help="time between weighings"),
        "frame_interval": Setting(600.0, "s", ge=1, le=86400, help="time between frames of the slope"),
        "settle": Setting(5.0, "s", ge=0, le=600, help="wait after an operator step before weighing (the "
                                                       "pan and the balance's filter settle)"),
        "balance_drift_std": Setting(0.0, "kg/s", ge=0, le=1e-6,
                                     help="std of the balance's zero drift (datasheet or a blank run), "
                                          "budgeted on the drying curve"),
    }
    STREAMS = {"mass": "kg", "water_content": "", "slope_angle": "deg", "slope_angle_std": "deg"}
    SOURCES = {"mass": "balance", "water_content": "balance", "slope_angle": "camera",
               "slope_angle_std": "camera"}
    ROLES = {"balance": (Balance,), "camera": (Camera,)}

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """A frame of the slope within ``duration``, and at least 8 weighings for the drying
        curve's fit."""
        s, problems = settings, []
        if s["frame_interval"] > s["duration"]:
            problems.append(f"settings.frame_interval: {s['frame_interval']:g} s exceeds duration "
                            f"({s['duration']:g} s): no frame of the slope otherwise")
        if s["mass_interval"] > s["duration"] / 8:
            problems.append(f"settings.mass_interval: {s['mass_interval']:g} s gives fewer than 8 weighings "
                            f"within duration ({s['duration']:g} s); the drying curve needs at least 8")
        return problems

    def images(self, bench_config) -> dict:
        return camera_frame_size(bench_config, "the granular-evaporation run file needs the camera's frame "
                                               "size [height, width]")

    def _frames_planned(self) -> int:
        return int(self.s["duration"] // self.s["frame_interval"]) + 1

    def plan(self) -> list[float]:
        return [self.s["frame_interval"]] * self._frames_planned()

    def _weigh(self, ctx, balance, what: str) -> float | None:
        """The next stable weight (kg); None (an event) when none came within the balance's
        timeout; over- or underload fails the run."""
        try:
            return balance.read_mass(stable=True).mass
        except OutOfRange as exc:
            raise RunFailed(f"{ctx.instruments.describe('balance')}: {what}: {exc}") from None
        except CommandRejected as exc:
            ctx.event(EventKind.NO_STABLE_WEIGHT, detail=f"{what}: {exc}"[:200])
            return None

    def _weigh_now(self, ctx, balance, what: str) -> float:
        for _ in range(5):
            m = self._weigh(ctx, balance, what)
            if m is not None:
                return m
        raise RunFailed(f"{ctx.instruments.describe('balance')}: no stable weight for {what} in 5 tries")

    def _load(self, ctx, balance) -> tuple[float, float]:
        """Tare, grains, water: the grains' mass and the run time of the wetting."""
        s = self.s
        ctx.prompt("put the empty tray on the balance pan and close the draught shield")
        if isinstance(balance, Tareable):
            ctx.event(EventKind.TARE, detail="empty tray", value=balance.tare(), units="kg")
        else:
            balance.zero()
            ctx.event(EventKind.ZERO, detail="empty tray")
        ctx.prompt(f"pour {s['grain_mass'] * 1e3:.1f} g of dry grains into the tray", action="load_grains",
                   mass=s["grain_mass"])
        ctx.sleep(s["settle"])
        grains = self._weigh_now(ctx, balance, "the dry grains")
        if grains <= 0:
            raise RunFailed(f"{ctx.instruments.describe('balance')}: the grains weigh {grains:.6g} kg")
        ctx.event(EventKind.GRAIN_MASS, detail="dry grains as weighed", value=grains, units="kg")
        water = s["water_content"] * grains
        ctx.prompt(f"add {water * 1e3:.2f} g of water, mix, shape the slope and confirm at once",
                   action="add_water", mass=water)
        t_wet = ctx.clock()
        ctx.event(EventKind.WETTING, detail="water added, slope shaped: drying starts", t=t_wet)
        ctx.sleep(s["settle"])
        wet = self._weigh_now(ctx, balance, "the wet grains")
        ctx.event(EventKind.WATER_MASS, detail="water as weighed", value=wet - grains, units="kg")
        ctx.event(EventKind.INITIAL_WATER_CONTENT, value=(wet - grains) / grains)
        return grains, t_wet

    def run(self, ctx) -> None:
        s = self.s
        balance = ctx.role("balance", Balance)
        cam = ctx.role("camera", Camera)
        grains, t_wet = self._load(ctx, balance)
        start = clock.now() - (ctx.clock() - t_wet)
        next_mass, next_frame, end = start, start, start + s["duration"]
        state = {"previous": None, "frames": 0, "water": math.nan}
        while True:
            ctx.checkpoint()
            now = clock.now()
            if now >= next_mass:
                self._mass(ctx, balance, grains, state)
                next_mass += s["mass_interval"]
            if now >= next_frame:
                self._frame(ctx, cam, state)
                next_frame += s["frame_interval"]
            wake = min(next_mass, next_frame)
            if wake > end:
                break
            # a real bench wakes every second to answer a pause; a simulated one jumps
            while (left := wake - clock.now()) > 0:
                ctx.checkpoint()
                clock.sleep(left if clock.simulated() else min(left, 1.0))

    def _mass(self, ctx, balance, grains: float, state: dict) -> None:
        m = self._weigh(ctx, balance, "drying")
        if m is None:
            return
        t = ctx.clock()
        ctx.record("mass", t, m)
        state["water"] = (m - grains) / grains
        ctx.record("water_content", t, state["water"])

    def _frame(self, ctx, cam, state: dict) -> None:
        f = cam.grab()
        ctx.record_frame("camera", f)
        t = ctx.run_time(f.timestamp)
        state["frames"] += 1
        ctx.progress(state["frames"], self._frames_planned(), "slope frames")
        try:
            r = measure_slope(f.image)
        except SlopeError as exc:
            ctx.event(EventKind.BAD_FRAME, detail=f"frame {f.index}: {exc}"[:200], t=t)
            return
        ctx.record("slope_angle", t, r["angle"])
        ctx.record("slope_angle_std", t, r["angle_std"])
        previous, state["previous"] = state["previous"], (r, t)
        if previous is None:
            return
        change = slope_change(previous[0], r)
        if change["failed"]:
            ctx.event(EventKind.SLOPE_FAILURE, detail=f"{change['fallen_area_px2']:.0f} px^2 fell; angle "
                      f"{previous[0]['angle']:.2f} -> {r['angle']:.2f} deg", t=0.5 * (t + previous[1]),
                      value=state["water"])

    @staticmethod
    def analyze(run) -> dict:
        return granular.analyze_run(run)

    @staticmethod
    def summary(r: dict) -> str:
        e = r["evaporation"]
        line = (f"drying curve: {e['rate'] * 3.6e6:.4g} +- {e['rate_std'] * 3.6e6:.2g} g/h "
                f"({e['rate_water_content'] * 360000:.4g} +- {e['rate_water_content_std'] * 360000:.2g} %/h of W)")
        if e.get("critical_time") is None:
            line += " (constant rate: the falling-rate period not resolved)"
        else:
            line += (f" until W_c = {100 * e['critical_water_content']:.4g} +- "
                     f"{100 * e['critical_water_content_std']:.2g} % "
                     f"at {e['critical_time'] / 3600:.3g} +- {e['critical_time_std'] / 3600:.2g} h; then to "
                     f"W_e = {100 * e['equilibrium_water_content']:.4g} +- "
                     f"{100 * e['equilibrium_water_content_std']:.2g} % "
                     f"with tau = {e['falling_rate_time_constant'] / 3600:.3g} +- "
                     f"{e['falling_rate_time_constant_std'] / 3600:.2g} h")
        lines = [line,
                 f"{'W from (%)':>11} {'W to (%)':>9} {'angle (deg)':>16} {'frames':>6}"]
        for p in r["angle_vs_water_content"]:
            lines.append(f"{100 * p['water_content_from']:>11.4g} {100 * p['water_content_to']:>9.4g} "
                         f"{p['angle']:>8.2f} +- {p['angle_std']:<5.2f} {p['frames']:>6}")
        for i, f in enumerate(r["failures"], 1):
            lines.append(f"failure {i}: {f['time'] / 3600:.3f} +- {f['time_std'] / 3600:.2g} h after wetting, "
                         f"W = {100 * f['water_content']:.4g} +- {100 * f['water_content_std']:.2g} %, "
                         f"{f['angle_before']:.1f} -> {f['angle_after']:.1f} deg")
        if not r["failures"]:
            lines.append("no layer fell")
        if r["flags"]:
            lines.append("flags: " + "; ".join(r["flags"]))
        return "\n".join(lines)
