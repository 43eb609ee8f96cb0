"""Capillary rise in a vertical tube (Lambert 2010, sec. 6.9.5, figures 6.47-6.48): a glass
tube on a positioner is lowered onto a liquid bath; a back-lit high-speed camera records the
meniscus from before contact until the height is steady or a time limit.

Steps: clean the tube and fill the bath (operator; the simulated world does them), move the
tube above the bath, take reference frames (the tube's bore and the bath level from the image:
analysis.image.tube), approach slowly while recording every frame; contact is the first frame
whose apex stands ``contact_px`` above the bath: the stage halts at once; frames are then
recorded at the camera's full rate until the apex height varied less than
``settle_tolerance`` over ``settle_time`` (after ``min_record``), or ``max_duration``. The
tube radius, liquid and temperature come from the bench file's [sample] and are recorded as
events with their units; the analysis is analysis.rise_fit.
"""
from __future__ import annotations

import math

from capillab import clock
from capillab.analysis import figures, rise_fit
from capillab.analysis.events import EventKind
from capillab.analysis.image import tube
from capillab.daq.errors import ConfigError, RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.interfaces import Camera, Positioner

from .base import Protocol, Views, camera_frame_size
from .motion import Approach, approach_until, bounded_move, prepare_stage, segment_poll


class CapillaryRise(Protocol):
    NAME = "capillary-rise"
    #: reanalysis: the image scale and the rise model fitted
    ANALYSIS_SETTINGS = frozenset({"pixel_size", "rise_model"})
    VIEWS = Views(figures=figures.capillary_rise_figures, headline="rise")
    BENCH = "capillary-rise"
    SETTINGS = {
        "approach_start": Setting(None, "m", help="stage position with the tube end above the bath"),
        "approach_limit": Setting(None, "m", help="lowest stage position: no contact by then fails the run"),
        "approach_speed": Setting(1e-3, "m/s", gt=0, le=5e-3, help="speed of the final approach"),
        "contact_px": Setting(3.0, "", gt=0, help="apex height above the bath that is contact, in pixels"),
        "max_duration": Setting(1.5, "s", gt=0, help="record at most this long after contact"),
        "min_record": Setting(0.4, "s", ge=0, help="record at least this long after contact"),
        "settle_time": Setting(0.15, "s", gt=0, help="window of the settle criterion"),
        "settle_tolerance": Setting(20e-6, "m", gt=0, help="apex height range in the window that is steady"),
        "pixel_size": Setting(0.0, "m", ge=0, help="m/px (0: the camera's calibration)"),
        "reference_frames": Setting(5, kind=int, ge=1, help="frames of the tube above the bath"),
        "rise_model": Setting("entrance", kind=str, choices=("entrance", "6.17"),
                              help="the rise law fitted: eq. 6.17 with the tube entrance's added mass and "
                                   "Bernoulli loss (Szekely 1971), or eq. 6.17 alone; the other is the "
                                   "model-form term of the budget"),
        "max_sample_gap": Setting(0.3, "s", gt=0, help="longest silence of the camera while the stage moves"),
        "travel_speed": Setting(0.5e-3, "m/s", gt=0, le=5e-3, help="speed of the move to approach_start (the "
                                "tube over its bath)"),
        "max_blind_travel": Setting(20e-6, "m", gt=0, le=1e-3, help="a move never runs more than "
                                    "this past the last position read (protocols/motion.py)"),
    }
    STREAMS = {"apex_height": "m", "stage_position": "m"}
    SOURCES = {"apex_height": "camera", "stage_position": "stage"}
    ROLES = {"stage": (Positioner,), "camera": (Camera,)}

    def __init__(self, settings: dict):
        super().__init__(settings)
        for key in ("approach_start", "approach_limit"):
            if settings.get(key) is None:
                raise ConfigError(f"setting {key} is needed (stage positions of this bench)")
        if not settings["approach_limit"] < settings["approach_start"]:
            raise ConfigError("setting approach_limit must lie below approach_start (the tube is lowered)")

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """The least record within the longest (the stage positions are the bench's: the
        constructor checks them)."""
        if settings["min_record"] > settings["max_duration"]:
            return [f"settings.min_record: must not exceed max_duration ({settings['max_duration']:g} s), "
                    f"got {settings['min_record']:g} s"]
        return []

    def images(self, bench_config) -> dict:
        return camera_frame_size(bench_config, "the capillary-rise run file needs the camera's frame size "
                                               "[height, width]")

    def _sample(self, ctx):
        sample = ctx.sample or {}
        if not sample.get("tube_radius"):
            raise ConfigError("sample.tube_radius: the tube's inner radius is needed")
        if not sample.get("liquid"):
            raise ConfigError("sample.liquid: the liquid is needed")
        ctx.event(EventKind.TUBE, detail=str(sample.get("tube", "")), value=float(sample["tube_radius"]), units="m")
        if sample.get("temperature"):
            ctx.event(EventKind.TEMPERATURE, detail=str(sample["liquid"]), value=float(sample["temperature"]),
                      units="K")
        return sample

    def run(self, ctx) -> None:
        s = self.s
        stage = ctx.role("stage", Positioner)
        cam = ctx.role("camera", Camera)
        sample = self._sample(ctx)
        self._stage = stage
        prepare_stage(ctx, stage, "the tube stage")
        ctx.prompt("clean the tube (rinse, dry) and mount it vertically", action="clean")
        ctx.prompt(f"fill the bath with {sample['liquid']}", action="fill")
        # read often enough (at most every 50 ms) that a segment is extended before its end
        speed, blind = s["travel_speed"], s["max_blind_travel"]
        bounded_move(ctx, stage, s["approach_start"], speed, blind, Approach(poll=segment_poll(blind, speed, 0.05)))
        geom, bath, pixel = self._reference(ctx, cam)
        ctx.event(EventKind.APPROACH, detail=f"to {s['approach_limit']:.6g} m", value=s["approach_speed"], units="m/s")
        t_contact = self._approach(ctx, cam, stage, geom, bath, pixel)
        ctx.event(EventKind.RECORD, detail="rise", t=t_contact)
        self._rise(ctx, cam, geom, bath, pixel, t_contact)
        ctx.event(EventKind.RECORD_END)

    def _reference(self, ctx, cam):
        frames = []
        for _ in range(self.s["reference_frames"]):
            f = cam.grab()
            ctx.record_frame("camera", f)
            frames.append(f)
        try:
            geom = tube.tube_geometry(frames[-1].image)
            bath = tube.bath_level(frames[-1].image, geom)
        except tube.TubeError as exc:
            raise RunFailed(f"{ctx.instruments.describe('camera')}: reference frame: {exc}") from None
        pixel = self.s["pixel_size"] or frames[-1].pixel_size
        if not pixel:
            raise RunFailed(f"{ctx.instruments.describe('camera')}: no pixel size "
                            "(calibrate the camera or set pixel_size)")
        ctx.event(EventKind.REFERENCE_FRAME, detail="bath level", value=bath["row"], units="px")
        ctx.event(EventKind.PIXEL_SIZE, detail="m per pixel", value=float(pixel), units="m/px")
        ctx.event(EventKind.BORE, detail="bore radius from the image", value=geom["bore_radius"] * pixel, units="m")
        return geom, bath["row"], float(pixel)

    def _height(self, ctx, frame, geom, bath, pixel) -> float:
        ctx.record_frame("camera", frame)
        h = tube.apex_quick(frame.image, geom, bath) * pixel
        if math.isfinite(h):
            ctx.record("apex_height", ctx.run_time(frame.timestamp), h)
        return h

    def _approach(self, ctx, cam, stage, geom, bath, pixel) -> float:
        """Down in bounded segments (protocols/motion.approach_until) until a frame shows the
        liquid in the bore; the contact position is read once the halt is confirmed."""
        s = self.s
        threshold = s["contact_px"] * pixel

        def crossed():
            f = cam.grab()
            return f if self._height(ctx, f, geom, bath, pixel) > threshold else None

        frame, p = approach_until(ctx, stage, s["approach_limit"], s["approach_speed"],
                                  s["max_blind_travel"], crossed, ("apex_height", "stage_position"))
        if frame is None:
            # The frames are read from the camera's memory: "no contact" is decided only on a
            # frame exposed after the stage was seen at the limit.
            arrived = clock.now()
            while (f := cam.grab()).timestamp < arrived:
                ctx.checkpoint()
            if self._height(ctx, f, geom, bath, pixel) <= threshold:
                raise RunFailed(f"no contact with the bath down to {s['approach_limit']:.6g} m "
                                f"({ctx.instruments.describe('camera')} saw no liquid rise in the tube)")
            frame = f
        t = ctx.run_time(frame.timestamp)
        ctx.event(EventKind.CONTACT, detail="liquid in the bore", t=t, value=p, units="m")
        return t

    def _rise(self, ctx, cam, geom, bath, pixel, t_contact) -> None:
        s = self.s
        times, heights = [], []
        t_end = clock.now() + s["max_duration"] + 5.0      # a wall-clock guard on top of the frame clock
        while True:
            ctx.checkpoint()
            f = cam.grab()
            t = ctx.run_time(f.timestamp)
            h = self._height(ctx, f, geom, bath, pixel)
            times.append(t)
            heights.append(h)
            since = t - t_contact
            if since >= s["max_duration"] or clock.now() > t_end:
                ctx.event(EventKind.TIME_LIMIT, detail="height not steady", t=t, value=since, units="s")
                return
            if since >= max(s["min_record"], s["settle_time"]):
                window = [hh for tt, hh in zip(times, heights) if tt >= t - s["settle_time"] and math.isfinite(hh)]
                if len(window) >= 5 and max(window) - min(window) < s["settle_tolerance"]:
                    ctx.event(EventKind.SETTLED, detail="apex height steady", t=t, value=since, units="s")
                    return

    def hold(self, ctx):
        ctx.role("stage", Positioner).halt()

    @staticmethod
    def analyze(run) -> dict:
        return rise_fit.analyze_run(run)

    @staticmethod
    def summary(r: dict) -> str:
        lines = [f"equilibrium height {r['equilibrium_height'] * 1e3:.4g} +- "
                 f"{r['equilibrium_height_std'] * 1e3:.2g} mm "
                 f"and static angle {r['static_angle']:.3g} +- {r['static_angle_std']:.2g} deg (the best law's fit)",
                 f"final height {r['final_height'] * 1e3:.4g} +- {r['final_height_std'] * 1e3:.2g} mm, Jurin "
                 f"{r['jurin_height'] * 1e3:.4g} mm at the final angle {r['final_angle']:.3g} deg "
                 f"({r['static_angle_from_height']:.3g} deg from the height)",
                 f"{'law':>22} {'parameter':>20} {'rms (um)':>9} {'AIC':>10}"]
        for law, v in r["laws"].items():
            par = f"{v['parameter']:.4g} +- {v['parameter_std']:.2g}" if v.get("parameter_name") else "-"
            lines.append(f"{law:>22} {par:>20} {v['residual_rms'] * 1e6:>9.3g} {v['aic']:>10.1f}")
        lines.append(f"best: {r['best_law']}; regimes: {', '.join(x['regime'] for x in r['regimes'])}")
        return "\n".join(lines)
