"""Pull-off: approach a wetted gripper to a component, detect the bridge (jump-in) and the
solid contact, dwell, retract at constant speed, detect the rupture; N cycles (Lambert 2010, sec. 5.2.1,
5.4). The force comes from any ForceSensor (a cantilever beam read by a displacement
sensor, or the FT-S270); the gripper rides on a Positioner (the M-126 on its C-863).
"""
from __future__ import annotations

import functools
import math

from capillab import clock
from capillab.analysis import figures, pulloff, reanalysis
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError, RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.interfaces import (
    BeamForceSensor,
    Camera,
    ForceSensor,
    Positioner,
    RatedForceSensor,
    Tareable,
)

from .base import LivePlot, Protocol, Views
from .motion import (
    Approach,
    BoundedMove,
    approach_until,
    bounded_move,
    clamped_travel,
    prepare_stage,
)


@functools.cache
def _reads_a_beam(cls: type) -> bool:
    """A BeamForceSensor (deflection and force) or a plain ForceSensor; asked once per driver
    class, since a runtime Protocol check walks every member on each call of a fast loop."""
    return issubclass(cls, BeamForceSensor)


def _live_model(sample: dict) -> dict | None:
    """The model pull-off force and rupture distance for the bench's sample (the live plot's
    line and table column; about a second of solver time); None without a liquid."""
    if not sample.get("liquid"):
        return None
    return {k: float(v) for k, v in pulloff.model_for_sample(sample).items() if isinstance(v, (int, float))}


class PullOff(Protocol):
    NAME = "pull-off"
    #: reanalysis: the phases are re-detected from the streams with the thresholds
    #: (analysis.pulloff_detect); the blind travel flags a rupture bracket wider than the stage ran
    #: blind
    ANALYSIS_SETTINGS = frozenset({"contact_force", "jump_in_force", "rupture_force"})
    RECORD_SETTINGS = frozenset({"max_blind_travel"})
    VIEWS = Views(
        nexus_plot=("streams:force", "streams:stage_position"),
        live_plot=LivePlot("force-position", "force vs position", model=_live_model),
        # the top solid moves with the gap, so its dry reference's faces do not fit later frames
        camera=("bridge", False),
        figures=figures.pulloff_figures, headline="force_distance",
        redetect=reanalysis.redetect_pulloff)
    BENCH = "pull-off"
    STREAMS = {"force": "N", "deflection": "m", "stage_position": "m"}
    ROLES = {"force": (ForceSensor,), "stage": (Positioner,)}
    OPTIONAL_ROLES = {"camera": (Camera,)}
    SOURCES = {"force": "force", "deflection": "force", "stage_position": "stage"}
    SETTINGS = {
        "cycles": Setting(3, kind=int, ge=1, le=10_000, help="approach/retract cycles",
                          why="about a day of cycles; a longer series is a campaign of runs"),
        "approach_start": Setting(None, "m", help="stage position to start each approach from"),
        "approach_limit": Setting(None, "m", help="the stage never goes below this position"),
        "approach_speed": Setting(200e-6, "m/s", gt=0, help="approach speed"),
        "retract_speed": Setting(100e-6, "m/s", gt=0, help="retract speed"),
        "retract_distance": Setting(0.6e-3, "m", gt=0, help="retract travel from the contact position"),
        "travel_speed": Setting(1e-3, "m/s", gt=0, help="speed of the moves between cycles"),
        "dwell": Setting(0.5, "s", ge=0, help="time held in contact"),
        "contact_force": Setting(20e-6, "N", gt=0, help="compressive preload above the capillary pull "
                                                  "that marks solid contact"),
        "jump_in_force": Setting(10e-6, "N", gt=0, help="attraction that marks the bridge forming"),
        "rupture_force": Setting(3e-6, "N", gt=0, help="attraction below which the bridge has ruptured"),
        "force_limit": Setting(4e-3, "N", gt=0, help="interlock: stop and fail beyond this force magnitude"),
        "tare": Setting(True, kind=bool, help="zero the force sensor before the first cycle"),
        "frames_per_retract": Setting(2, kind=int, ge=0, help="with a camera: frames taken during each "
                                                             "retract (the stage holds for each)"),
        "frame_travel": Setting(50e-6, "m", gt=0, help="with a camera: retract travel between the frames "
                                                       "(the first at this travel past contact)"),
    }

    def __init__(self, settings: dict):
        self.s = settings
        self._move: BoundedMove | None = None     # the move in progress, for resume
        self._next_sample = -math.inf             # clock time of the next paced sample
        self._stage: Positioner | None = None        # the run's instruments, for pause and resume
        self._force: ForceSensor | None = None
        self._camera: Camera | None = None
        if settings["approach_limit"] >= settings["approach_start"]:
            raise ConfigError("settings.approach_limit: must lie below approach_start")

    SETTINGS = {**SETTINGS,
                "max_blind_travel": Setting(20e-6, "m", gt=0, help="a move never runs more than this past "
                                                             "the last monitored sample"),
                "max_sample_gap": Setting(0.1, "s", gt=0, help="while moving, a stream silent for longer "
                                                         "trips the sample watchdog"),
                "sample_period": Setting(10e-3, "s", ge=0, le=0.05, help="time between two force samples: "
                                         "10 ms is 1 um of a 100 um/s retract (0: as fast as the links answer, "
                                         "about 1.7 ms on an LK-G at 115200 baud)")}

    # --- helpers --------------------------------------------------------------------------
    def _sample(self, ctx, force_sensor, stage, check: bool = True):
        period = self.s["sample_period"]
        if period > 0:              # paced sampling: one sample every period, not as fast as the links go
            now = clock.now()
            if now < self._next_sample:
                clock.sleep_until(self._next_sample)
            self._next_sample = max(now, self._next_sample) + period
        t = ctx.clock()
        with ctx.reading("force"):
            if _reads_a_beam(type(force_sensor)):
                d = force_sensor.deflection()
                f = force_sensor.force_from_deflection(d)
            else:
                d, f = None, force_sensor.read_force()
        if d is not None:
            ctx.record("deflection", t, d)
        ctx.record("force", t, f)
        with ctx.reading("stage"):
            p = stage.position()
            ctx.record("stage_position", ctx.clock(), p)
            if check and self._move is not None:   # not while paused: the stage holds
                self._move.advance(p)
        if check:
            ctx.checkpoint()
        return f, p

    def _track(self, move: BoundedMove | None) -> None:
        self._move = move

    def _how(self) -> Approach:
        """Moves watched by the force and stage streams; ``_sample`` reads and records the stage
        and extends the move (protocols/motion.py)."""
        return Approach(("force", "stage_position"), None, track=self._track)

    def _move_to(self, ctx, stage, force_sensor, target, velocity, sample=None) -> float:
        """A bounded move sampling force and stage; the position read at rest on arrival."""
        def step():
            out = self._sample(ctx, force_sensor, stage)
            if sample is not None:
                sample(*out)

        return bounded_move(ctx, stage, target, velocity, self.s["max_blind_travel"], self._how(), step)

    # --- pause: hold where we are, keep recording, carry on ----------------------------------
    def hold(self, ctx):
        if self._stage is not None:      # a pause before run() has nothing to hold
            self._stage.halt()

    def idle(self, ctx):
        self._sample(ctx, self._force, self._stage, check=False)

    def resume(self, ctx):
        if self._move is not None and self._stage is not None:
            self._move.start(self._stage.position())

    def _travel(self, ctx, stage, force_sensor, target):
        self._move_to(ctx, stage, force_sensor, target, self.s["travel_speed"])

    # --- camera -----------------------------------------------------------------------------
    def images(self, bench_config) -> dict | None:
        roles = bench_config.get("roles") or {}
        if "camera" not in roles:
            return None
        size = (bench_config["instruments"][roles["camera"]].get("frame_size") or [768, 1024])
        return {"camera": tuple(size)}

    def _frame(self, ctx, cycle: int, phase: str, travel: float) -> None:
        """One side-view frame while the stage holds: the liquid's volume and contact angles
        (Lambert 2010 sec. 5.2.1: the meniscus filmed from the side)."""
        if self._camera is None:        # the callers ask for frames only with a camera
            return
        ctx.record_frame("camera", self._camera.grab())
        ctx.event(EventKind.FRAME, cycle, phase, value=travel, units="m")

    # --- the sequence ---------------------------------------------------------------------
    def run(self, ctx) -> None:
        s = self.s
        force_sensor = ctx.role("force", ForceSensor)
        stage = ctx.role("stage", Positioner)
        self._stage, self._force = stage, force_sensor
        self._camera = ctx.role("camera", Camera, required=False)
        ctx.interlocks.add("force", -s["force_limit"], s["force_limit"], "setting force_limit")
        if isinstance(force_sensor, RatedForceSensor):
            rating = force_sensor.trip_level
            ctx.interlocks.add("force", -rating, rating, f"{force_sensor.name} rating")
        limits = prepare_stage(ctx, stage, positions={k: s[k] for k in ("approach_start", "approach_limit")},
                               stream="stage_position")
        assert limits is not None, "prepare_stage reads the limits when it is given positions"
        _, hi = limits
        ctx.event(EventKind.STEP, detail="moving to the approach start")
        self._travel(ctx, stage, force_sensor, s["approach_start"])
        if s["tare"] and isinstance(force_sensor, Tareable):
            zero = force_sensor.tare()
            ctx.event(EventKind.TARE, detail="force sensor zeroed", value=zero)
        sample = ctx.sample
        text = f"dispense {sample.get('volume', '?')} m^3 of {sample.get('liquid', '?')} on the gripper"
        if self._camera is not None:
            ctx.prompt("gripper still dry: the camera takes the reference image", action="dry")
            ctx.record_frame("camera", self._camera.grab())
            ctx.event(EventKind.REFERENCE_FRAME, detail="dry solids, before dispensing")
            ctx.prompt(text, action="wet")
        else:
            ctx.prompt(text)
        with clamped_travel(ctx, stage, s["approach_limit"] - 1e-6, hi):
            for cycle in range(s["cycles"]):
                ctx.progress(cycle, s["cycles"], "cycles")
                self._cycle(ctx, cycle, stage, force_sensor)
        ctx.progress(s["cycles"], s["cycles"], "cycles")
        ctx.event(EventKind.STEP, detail="back to the approach start")
        self._travel(ctx, stage, force_sensor, s["approach_start"])

    def _cycle(self, ctx, cycle, stage, force_sensor):
        s = self.s
        ctx.event(EventKind.APPROACH, cycle)
        contact_stage = self._approach(ctx, cycle, stage, force_sensor)
        if self._camera is not None:
            self._frame(ctx, cycle, "contact", 0.0)
        end = ctx.clock() + s["dwell"]
        while ctx.clock() < end:
            self._sample(ctx, force_sensor, stage)
        ctx.event(EventKind.RETRACT, cycle)
        peak = 0.0
        ruptured = False
        final = min(contact_stage + s["retract_distance"], stage.limits()[1])
        n_frames = s["frames_per_retract"] if self._camera is not None else 0
        stops = [contact_stage + (k + 1) * s["frame_travel"] for k in range(n_frames)]
        last = {"f": 0.0}

        def watch(f, p):
            nonlocal peak, ruptured
            last["f"] = f
            peak = max(peak, -f)
            if not ruptured and peak > s["jump_in_force"] and -f < s["rupture_force"]:
                ruptured = True
                ctx.event(EventKind.RUPTURE, cycle, f"stage {p:.7g} m", value=peak, units="N")

        for target in [x for x in stops if x < final] + [final]:
            p = self._move_to(ctx, stage, force_sensor, target, s["retract_speed"], watch)
            if target != final and not ruptured:        # the bridge still holds: film it
                self._frame(ctx, cycle, "retract", p - contact_stage)
        f = last["f"]
        if not ruptured:
            ctx.event(EventKind.NO_RUPTURE, cycle, "bridge still holds at the end of the retract",
                      value=-f, units="N")
        ctx.event(EventKind.RETRACTED, cycle)

    def planned_frames(self) -> int:
        """With a camera: the dry reference, then per cycle the contact and the retract frames."""
        return 1 + self.s["cycles"] * (1 + self.s["frames_per_retract"])

    def _approach(self, ctx, cycle, stage, force_sensor) -> float:
        """Down in bounded segments until the force shows solid contact (after the bridge, or a
        push without one); the contact position read once the halt is confirmed."""
        s = self.s
        seen = {"bridged": False, "f_min": math.inf}

        def crossed():
            f, p = self._sample(ctx, force_sensor, stage)
            if not seen["bridged"] and f < -s["jump_in_force"]:
                seen["bridged"] = True
                ctx.event(EventKind.JUMP_IN, cycle, f"at stage {p:.7g} m", value=f, units="N")
            seen["f_min"] = min(seen["f_min"], f)
            if f > seen["f_min"] + s["contact_force"] and (seen["bridged"] or f > s["contact_force"]):
                return f, p
            return None

        hit, contact = approach_until(ctx, stage, s["approach_limit"], s["approach_speed"],
                                      s["max_blind_travel"], crossed, how=self._how())
        if hit is None:
            raise RunFailed(f"cycle {cycle + 1}: no contact down to the approach limit "
                            f"{s['approach_limit']:.6g} m")
        ctx.event(EventKind.CONTACT, cycle, f"at stage {hit[1]:.7g} m", value=hit[0], units="N")
        return contact

    def plan(self) -> list[float]:
        """Per cycle: the approach over about the retract distance, the dwell and the retract."""
        s = self.s
        cycle = s["retract_distance"] / s["approach_speed"] + s["dwell"] + s["retract_distance"] / s["retract_speed"]
        return [cycle] * s["cycles"]

    # --- analysis -------------------------------------------------------------------------
    @staticmethod
    def analyze(run) -> dict:
        return pulloff.analyze_run(run)

    @staticmethod
    def summary(result: dict) -> str:
        lines = [f"{'cycle':>5} {'pull-off force':>22} {'rupture distance':>20}"]
        n = len(result["pull_off_force"])
        f_std = result.get("pull_off_force_cycle_std") or [float("nan")] * n
        d_std = result.get("rupture_distance_std") or [float("nan")] * n
        for i, (f, fs, d, ds) in enumerate(zip(result["pull_off_force"], f_std, result["rupture_distance"], d_std)):
            # a cycle stopped before its rupture has no distance: a dash, never "nan"
            dist = f"{d * 1e6:>9.1f} +- {ds * 1e6:4.1f} um" if math.isfinite(d) else f"{'-':>20}"
            lines.append(f"{i + 1:>5} {f * 1e6:>10.2f} +- {fs * 1e6:5.2f} uN {dist}")
        if result.get("model_pull_off_force_per_cycle"):
            lines.append(f"per cycle, model from the {result.get('model_inputs', 'sample')} inputs:")
            for i, (v, m, ms) in enumerate(zip(result["volume"], result["model_pull_off_force_per_cycle"],
                                              result["model_pull_off_force_per_cycle_std"])):
                lines.append(f"{i + 1:>5} volume {v * 1e12:8.3f} nL   model {m * 1e6:8.2f} +- {ms * 1e6:.2f} uN")
        if "model_pull_off_force" in result:
            def pm(key, scale):                  # "+- std" when the model carries one
                std = result.get(f"{key}_std")
                return f" +- {std * scale:.3g}" if isinstance(std, float) and math.isfinite(std) else ""

            lines.append(f"model (non-pinned meniscus): pull-off {result['model_pull_off_force'] * 1e6:.2f}"
                         f"{pm('model_pull_off_force', 1e6)} uN, rupture {result['model_rupture_distance'] * 1e6:.1f}"
                         f"{pm('model_rupture_distance', 1e6)} um; Israelachvili "
                         f"{result['model_israelachvili_force'] * 1e6:.2f}{pm('model_israelachvili_force', 1e6)} uN")
        lines += [f"note: {n}" for n in result.get("ignored_overrides", [])]
        # a volume or pixel size that is not the frames' and the recorded camera's: said where
        # the numbers are (capillab analyze says the instruments' own, instrument_flags)
        lines += [f"flag: {f}" for f in result.get("input_flags", [])]
        return "\n".join(lines)


PROTOCOL = PullOff
