"""Gripper characterization (Lambert 2010, sec. 6.2.4): contact-angle hysteresis of a gripper
and its liquid feeding by dipping, both watched by the back-lit side camera.

``contact-angle-hysteresis``: a liquid bridge between the gripper's face and a substrate; the
gripper moves down slowly ("a few microns per second, in a quasi static configuration") to
advance its contact line, then up to recede it; ``images`` frames at the end of each phase;
left and right angles at the gripper face from the bridge image mode.

``gripper-feeding``: the gripper is dipped into the tank ("the immersion height is at least two
times the gripper diameter d and the immersion speed is about a few tens of um/s") and withdrawn
to the imaging position, ``dips`` times; the hanging drop is measured by the pendant image mode
(analysis.image.pendant): h/d (eq. 6.2), the contact angle at the gripper, Bo = rho g d^2 / gamma.

Campaign inputs (settings, ``--set`` or a [settings] file; empty falls back to [sample]):
``gripper`` (an id, sample.gripper), ``coating`` ("coated"/"uncoated"/"" as catalogued),
``liquid`` (a name of analysis.liquids, sample.liquid), ``gripper_diameter`` (nominal d,
sample.gripper_radius x 2). The simulated world mounts what the run asks for (operator action
``mount``).
"""
from __future__ import annotations

import numpy as np

from capillab.analysis import figures
from capillab.analysis import gripper as analysis
from capillab.analysis.errors import ModelError
from capillab.analysis.events import EventKind
from capillab.analysis.liquids import liquid as find_liquid
from capillab.daq.errors import ConfigError, RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.interfaces import Camera, Positioner

from .base import Protocol, Views, camera_frame_size
from .motion import Approach, bounded_move, prepare_stage, segment_poll

IMAGE_LIMIT = 65535.0

COMMON = {
    "gripper": Setting("", kind=str, help="gripper id (empty: sample.gripper, else H)"),
    "coating": Setting("", kind=str, choices=("", "coated", "uncoated"),
                       help="the gripper's coating (empty: as catalogued)"),
    "liquid": Setting("", kind=str, help="liquid name from analysis.liquids (empty: sample.liquid)"),
    "gripper_diameter": Setting(0.0, "m", ge=0, help="nominal gripper diameter (0: 2 x sample.gripper_radius, "
                                                     "else 0.5 mm)"),
    "start": Setting(None, "m", help="stage position of the imaging view"),
    "images": Setting(5, kind=int, ge=1, le=100, help="frames measured per phase / per dip"),
    "settle": Setting(0.2, "s", ge=0, help="wait after each move before imaging"),
    "pixel_size": Setting(0.0, "m", ge=0, help="m/px (0: the camera's calibration)"),
    "max_sample_gap": Setting(0.5, "s", gt=0, help="longest silence of the stage stream while moving"),
    "max_blind_travel": Setting(20e-6, "m", gt=0, le=1e-3, help="a move never runs more than this past the "
                                "stage's last reading", why="a segment longer than a millimetre is no bound "
                                                            "at these gaps"),
}


class _GripperBase(Protocol):
    STREAMS = {"stage_position": "m"}
    SOURCES = {"stage_position": "stage"}
    ROLES = {"stage": (Positioner,), "camera": (Camera,)}

    def __init__(self, settings: dict):
        super().__init__(settings)
        self._last_index = None          # the camera's last frame index (a jump: frames lost)
        if settings.get("start") is None:
            raise ConfigError("setting start is needed (the stage position of the imaging view)")

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """The liquid, when named, is one analysis.liquids knows."""
        if settings.get("liquid"):
            try:
                find_liquid(settings["liquid"])
            except ModelError as exc:
                return [f"settings.liquid: {exc}"]
        return []

    def images(self, bench_config) -> dict:
        return camera_frame_size(bench_config, f"the {self.NAME} run file needs the camera's frame size "
                                               "[height, width]")

    def diameter(self, sample: dict) -> float:
        return (self.s.get("gripper_diameter") or 2 * float(sample.get("gripper_radius") or 0.0) or 0.5e-3)

    def _setup(self, ctx):
        sample = ctx.sample or {}
        gripper = self.s["gripper"] or str(sample.get("gripper") or "") or "H"
        name = self.s["liquid"] or str(sample.get("liquid") or "")
        if not name:
            raise ConfigError("setting liquid (or sample.liquid) is needed")
        liq = find_liquid(name)
        d = self.diameter(sample)
        ctx.event(EventKind.GRIPPER, detail=f"{gripper} {self.s['coating'] or 'as catalogued'}", value=d, units="m")
        ctx.event(EventKind.LIQUID, detail=liq.name, value=liq.surface_tension, units="N/m")
        ctx.event(EventKind.LIQUID_DENSITY, detail=liq.name, value=liq.density, units="kg/m^3")
        ctx.prompt(f"mount gripper {gripper} ({self.s['coating'] or 'as catalogued'}); use {liq.name}",
                   action="mount", gripper=gripper, coating=self.s["coating"], liquid=liq.name)
        return liq

    def _move(self, ctx, stage, target: float, speed: float) -> None:
        """To ``target`` at ``speed`` in bounded segments (protocols/motion.bounded_move), each
        stage reading recorded, with a timeout; read often enough (at most every 50 ms) that a
        segment is extended before the stage reaches its end."""
        blind = self.s["max_blind_travel"]
        bounded_move(ctx, stage, target, speed, blind, Approach(poll=segment_poll(blind, speed, 0.05)))

    def _frames(self, ctx, cam, n: int, cycle: int, what: str) -> None:
        """``n`` good frames: a frame with non-finite or out-of-range levels is an event and is
        replaced (up to n more tries); a skipped camera index is a ``frame-dropped`` event."""
        ctx.event(EventKind.RECORD, cycle, detail=what)
        got, tries = 0, 0
        last = self._last_index
        while got < n:
            ctx.checkpoint()
            f = cam.grab()
            tries += 1
            if last is not None and f.index > last + 1:
                ctx.event(EventKind.FRAME_DROPPED, cycle, detail=f"{f.index - last - 1} frame(s) lost before {f.index}",
                          value=f.index - last - 1)
            last = self._last_index = f.index
            img = np.asarray(f.image)
            if not np.isfinite(img).all() or img.min() < 0 or img.max() >= IMAGE_LIMIT:
                ctx.event(EventKind.BAD_FRAME, cycle, detail=f"frame {f.index}: non-finite or out-of-range levels "
                          f"({ctx.instruments.describe('camera')})", value=f.index)
                if tries >= 2 * n:
                    raise RunFailed(f"{ctx.instruments.describe('camera')}: {tries - got} bad frames of {tries}")
                continue
            ctx.record_frame("camera", f)
            if got == 0 and what in ("reference", "reference advancing check"):
                pixel = self.s["pixel_size"] or f.pixel_size
                if pixel:
                    ctx.event(EventKind.PIXEL_SIZE, detail="m per pixel", value=float(pixel), units="m/px")
            got += 1
        ctx.event(EventKind.RECORD_END, cycle, detail=what)

    def hold(self, ctx):
        ctx.role("stage", Positioner).halt()


class ContactAngleHysteresis(_GripperBase):
    NAME = "contact-angle-hysteresis"
    #: reanalysis: the image scale
    ANALYSIS_SETTINGS = frozenset({"pixel_size"})
    VIEWS = Views(figures=figures.hysteresis_figures, headline="angles")
    BENCH = "contact-angle-hysteresis"
    SETTINGS = {
        **COMMON,
        "advance_travel": Setting(50e-6, "m", gt=0, le=1e-3, help="downward travel that advances the line"),
        "recede_travel": Setting(80e-6, "m", gt=0, le=1e-3, help="upward travel (from the lowest point) that "
                                                                   "recedes it"),
        "speed": Setting(5e-6, "m/s", gt=0, le=1e-3, help="gripper speed (quasi-static: a few um/s)"),
        "reference_frames": Setting(1, kind=int, ge=1, le=10, help="dry frames at each imaging view"),
        "check_fraction": Setting(0.15, "", gt=0, lt=0.5, help="the check stop, this fraction of each travel "
                                                               "before its end"),
        "check_images": Setting(2, kind=int, ge=1, le=20, help="frames at each check stop"),
    }

    def run(self, ctx) -> None:
        s = self.s
        stage = ctx.role("stage", Positioner)
        cam = ctx.role("camera", Camera)
        low = s["start"] - s["advance_travel"]
        high = low + s["recede_travel"]
        prepare_stage(ctx, stage, "the gripper stage", positions={"start": s["start"], "start - advance_travel": low,
                                                                   "the receding end": high},
                      stream="stage_position")
        self._setup(ctx)
        f = s["check_fraction"]
        views = {"advancing check": low + f * s["advance_travel"], "advancing": low,
                 "receding check": high - f * s["recede_travel"], "receding": high}
        # dry references of the imaging views (the faces under the bridge: measure's dry
        # reference); no liquid yet, so these moves need not be quasi-static
        for i, (what, where) in enumerate(views.items()):
            self._move(ctx, stage, where, max(s["speed"], 1e-3))
            ctx.sleep(s["settle"])
            self._frames(ctx, cam, s["reference_frames"], -1 - i, f"reference {what}")
        self._move(ctx, stage, s["start"], max(s["speed"], 1e-3))
        ctx.prompt("put a drop on the substrate and wet the gripper face (a bridge at the start gap)",
                   action="dispense")
        ctx.sleep(s["settle"])
        for cycle, phase in enumerate(("advancing", "receding")):
            kind = EventKind.APPROACH if phase == "advancing" else EventKind.RETRACT
            ctx.event(kind, cycle, detail=f"{phase} to {views[phase]:.6g} m", value=s["speed"], units="m/s")
            # a stop short of the end: the angle there and at the end agree once the line moves
            for what, n in ((f"{phase} check", s["check_images"]), (phase, s["images"])):
                self._move(ctx, stage, views[what], s["speed"])
                ctx.sleep(s["settle"])
                self._frames(ctx, cam, n, cycle, what)

    @staticmethod
    def analyze(run) -> dict:
        return analysis.analyze_hysteresis_run(run)

    @staticmethod
    def summary(r: dict) -> str:
        return (f"advancing {r['advancing_angle']:.2f} +- {r['advancing_angle_std']:.2f} deg "
                f"(left {r['advancing_angle_left']:.2f}, right {r['advancing_angle_right']:.2f}), receding "
                f"{r['receding_angle']:.2f} +- {r['receding_angle_std']:.2f} deg (left {r['receding_angle_left']:.2f}, "
                f"right {r['receding_angle_right']:.2f}); hysteresis {r['hysteresis']:.2f} +- "
                f"{r['hysteresis_std']:.2f} deg" + (f"; flags: {', '.join(r['flags'])}" if r["flags"] else ""))


class GripperFeeding(_GripperBase):
    NAME = "gripper-feeding"
    #: reanalysis: the image scale
    ANALYSIS_SETTINGS = frozenset({"pixel_size"})
    VIEWS = Views(figures=figures.gripper_feeding_figures, headline="drop_shape")
    BENCH = "gripper-feeding"
    SETTINGS = {
        **COMMON,
        "surface": Setting(None, "m", help="stage position at which the gripper face meets the tank's surface"),
        "immersion": Setting(1.0e-3, "m", gt=0, help="immersion depth below the surface (at least 2 gripper "
                                                     "diameters, Lambert 2010 sec. 6.2.4)"),
        "immersion_speed": Setting(50e-6, "m/s", gt=0, le=5e-3, help="dipping and withdrawal speed "
                                                                       "(a few tens of um/s)"),
        "dwell": Setting(0.2, "s", ge=0, help="time immersed"),
        "dips": Setting(3, kind=int, ge=1, le=50, help="repetitions (a new drop each)"),
        "reference_frames": Setting(2, kind=int, ge=1, help="frames of the dry gripper"),
    }

    def __init__(self, settings: dict):
        super().__init__(settings)
        if settings.get("surface") is None:
            raise ConfigError("setting surface is needed (the stage position of the tank's surface)")
        if not settings["start"] > settings["surface"]:
            raise ConfigError("setting start must lie above surface (the imaging view is above the tank)")
        d = settings.get("gripper_diameter") or 0.5e-3
        if settings["immersion"] < 2 * d:
            raise ConfigError(f"setting immersion: {settings['immersion'] * 1e3:.4g} mm is less than 2 gripper "
                              f"diameters (2 x {d * 1e3:.4g} mm; Lambert 2010 sec. 6.2.4)")

    def run(self, ctx) -> None:
        s = self.s
        stage = ctx.role("stage", Positioner)
        cam = ctx.role("camera", Camera)
        bottom = s["surface"] - s["immersion"]
        prepare_stage(ctx, stage, "the gripper stage", positions={"start": s["start"], "surface - immersion": bottom},
                      stream="stage_position")
        d = self.diameter(ctx.sample or {})
        if s["immersion"] < 2 * d:
            raise ConfigError(f"setting immersion: {s['immersion'] * 1e3:.4g} mm is less than 2 gripper diameters "
                              f"(2 x {d * 1e3:.4g} mm from sample.gripper_radius)")
        self._setup(ctx)
        ctx.prompt("fill the tank", action="fill")
        self._move(ctx, stage, s["start"], max(s["immersion_speed"], 1e-3))
        ctx.sleep(s["settle"])
        self._frames(ctx, cam, s["reference_frames"], -1, "reference")
        bottom = s["surface"] - s["immersion"]
        for i in range(s["dips"]):
            ctx.event(EventKind.APPROACH, i, detail=f"dip to {bottom:.6g} m", value=s["immersion_speed"],
                      units="m/s")
            self._move(ctx, stage, bottom, s["immersion_speed"])
            ctx.sleep(s["dwell"])
            ctx.event(EventKind.RETRACT, i, detail="withdraw", value=s["immersion_speed"], units="m/s")
            self._move(ctx, stage, s["start"], s["immersion_speed"])
            ctx.sleep(s["settle"])
            self._frames(ctx, cam, s["images"], i, "hanging drop")
            ctx.progress(i + 1, s["dips"], "dips")

    @staticmethod
    def analyze(run) -> dict:
        return analysis.analyze_feeding_run(run)

    @staticmethod
    def summary(r: dict) -> str:
        return (f"h/d {r['hanging_height_ratio']:.4f} +- {r['hanging_height_ratio_std']:.4f} over {r['dips']} dips, "
                f"contact angle {r['contact_angle']:.2f} +- {r['contact_angle_std']:.2f} deg, Bo "
                f"{r['bond_number']:.4f}" + (f"; flags: {', '.join(r['flags'])}" if r["flags"] else ""))



