"""Axial acoustic radiation force by the wire technique (Lambert 2010, sec. 5.5, figures 5.19-5.21).

A sphere hangs on a thin wire in a standing-wave levitator driven at 39.6 kHz by a function
generator (33220A) through an amplifier; the wire base moves along the axis on a stage and is
read by a laser displacement sensor (Keyence LC-2440, sec. 5.5: "the axial position of the wire
base is monitored by a precision laser displacement sensor"). With the generator's output off
the wire hangs plumb: the camera's sphere position at a known base position gives the base's
offset in the levitator frame (the seed's z_las / z_cam / z of figure 5.20). Then the generator
is set up (sine, frequency, amplitude, output on), read back, and its amplitude adjusted until
the microphone reads the set pressure (sec. 5.5.2: "the pressure is set to ... p = 852 Pa"); a
microphone that reads no field with the output on fails the run. The base is stepped: at each
step the camera is watched until the sphere is still, and the stage position, the base sensor,
the sphere position, delta = z_sphere - z_base and the microphone pressure are recorded, with
every ``frame_every``-th frame of the sphere for the analysis to remeasure. A jump of the sphere
(an unstable zone, hatched in figure 5.20) is detected and ends the leg: the sweep turns back. A
leg also ends when |delta| leaves the linear range (about 6 mm, sec. 5.5.1). The generator's
output is switched off at the end (and, as a Stoppable, by the engine on any stop).

Wiring: generator -> amplifier -> levitator transducer; microphone -> conditioning amplifier ->
input ``daq`` (role ``microphone``); LC-2440 analog output -> ``daq`` (role ``base_sensor``,
optional: without it the base is the stage's position, and an event says so). Where the LC-2440
is beyond its range (``base_sensor_range``) the point's base is the stage's, referred to the
sensor at the plumb position, with an event (a reading within 0.5 % of full scale counts as
beyond: the analog output saturates there).

ASSUMPTIONS
| item | value | why |
|------|-------|-----|
| amplitude steps | rounded to 4 significant digits; read back within 0.1 % | the 33220A's amplitude resolution (4 digits, data sheet figure, not re-read) |
| pressure vs drive | linear (p proportional to Vpp): at most 5 proportional steps to within ``pressure_tolerance`` | a linear amplifier and transducer below saturation |
| no field | microphone below ``min_pressure`` (50 Pa, ~5 % of the seed's 852 Pa) | the conditioning amplifier's noise floor is a few Pa |
| LC-2440 beyond range | a reading within 0.5 % of full scale | the analog output saturates; its out-of-range value is not published |
"""  # noqa: E501
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from capillab import clock
from capillab.analysis import acoustic, figures
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError, RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.errors import LimitError
from capillab.drivers.interfaces import (
    BufferedInput,
    Camera,
    DisplacementSensor,
    Microphone,
    Positioner,
    Stoppable,
    Waveform,
    WaveformState,
)

from .acquire import blocks
from .base import Protocol, Views, camera_frame_size
from .motion import Approach, bounded_move, prepare_stage


class AcousticWire(Protocol):
    NAME = "acoustic-wire"
    #: reanalysis: the uncertainty inputs of the force budget; the wire's linear range ended the
    #: legs and the base sensor's range chose the base, as recorded
    ANALYSIS_SETTINGS = frozenset({"position_uncertainty", "wire_length_uncertainty", "pixel_size_uncertainty"})
    RECORD_SETTINGS = frozenset({"delta_max", "base_sensor_range"})
    VIEWS = Views(nexus_plot=("acoustic_force", "position"), figures=figures.acoustic_figures,
                  headline="acoustic_force")
    BENCH = "acoustic"
    SETTINGS = {
        "start": Setting(0.0, "m", help="stage position of the first step"),
        "plumb_position": Setting(4e-3, "m", help="stage position of the plumb reading (generator off)"),
        "stop": Setting(9.6e-3, "m", help="stage position where the forward leg ends at the latest"),
        "step": Setting(0.4e-3, "m", gt=0, help="base step"),
        "velocity": Setting(5e-3, "m/s", gt=0, help="stage velocity"),
        "max_blind_travel": Setting(20e-6, "m", gt=0, le=1e-3, help="a move never runs more than this past "
                                    "the stage's last reading (protocols/motion.py)"),
        "return_sweep": Setting(True, kind=bool, help="sweep back towards start after the forward leg"),
        "delta_max": Setting(6e-3, "m", gt=0, help="linear range of the wire (small tilt)"),
        "jump": Setting(1e-3, "m", gt=0, help="a sphere move larger than this in one step is a jump"),
        "settle_tolerance": Setting(3e-6, "m", gt=0, help="still: the last frames within this"),
        "settle_frames": Setting(5, kind=int, ge=2, help="frames that must agree"),
        "settle_timeout": Setting(5.0, "s", gt=0, help="longest wait for the sphere to be still"),
        "drive_frequency": Setting(39.6e3, "Hz", gt=0, help="levitator drive (seed: 39.6 kHz)"),
        "drive_amplitude": Setting(2.0, "V", gt=0, help="generator amplitude (Vpp) to start from"),
        "max_drive_amplitude": Setting(5.0, "V", gt=0, help="largest generator amplitude (Vpp) allowed"),
        "pressure": Setting(852.0, "Pa", ge=0, help="pressure set on the microphone (0: keep drive_amplitude)"),
        "pressure_tolerance": Setting(0.01, "", gt=0, le=0.5, help="relative, for setting the pressure"),
        "min_pressure": Setting(50.0, "Pa", gt=0, help="below this with the drive on there is no field"),
        "microphone_rate": Setting(1000.0, "Hz", gt=0, help="sampling rate of the microphone level"),
        "microphone_samples": Setting(20, kind=int, ge=1, help="samples averaged per step"),
        "base_sensor_range": Setting(6e-3, "m", gt=0, help="full range of the base sensor (LC-2440: 6 mm)"),
        "frame_every": Setting(4, kind=int, ge=0, help="record every n-th equilibrium's frame (0: none)"),
        "position_uncertainty": Setting(10e-6, "m", gt=0, help="tracker + plumb, per position"),
        "wire_length_uncertainty": Setting(1e-3, "m", ge=0, help="wire length measurement"),
        "pixel_size_uncertainty": Setting(0.01, "", ge=0, help="relative, camera scale"),
    }
    STREAMS = {"base": "m", "stage": "m", "base_sensor": "m", "sphere": "m", "delta": "m", "pressure": "Pa"}
    SOURCES = {"stage": "stage", "base_sensor": "base_sensor", "sphere": "camera", "pressure": "microphone"}
    ROLES = {"stage": (Positioner,), "camera": (Camera,), "daq": (BufferedInput,),
             "generator": (Waveform, WaveformState, Stoppable), "microphone": (Microphone,)}
    OPTIONAL_ROLES = {"base_sensor": (DisplacementSensor,)}

    def __init__(self, settings: dict):
        super().__init__(settings)
        if settings["stop"] == settings["start"]:
            raise ConfigError("settings start and stop: the sweep needs two different positions")
        if settings["drive_amplitude"] > settings["max_drive_amplitude"]:
            raise ConfigError("setting drive_amplitude must not exceed max_drive_amplitude")

    def images(self, bench_config) -> dict | None:
        if not self.s["frame_every"]:
            return None
        return camera_frame_size(bench_config, "the acoustic-wire run file keeps frames of the sphere; give "
                                 "the camera's frame size [height, width] or set frame_every = 0")

    # --- pieces ---------------------------------------------------------------------------
    def _settle(self, ctx, camera):
        """(the sphere's position once the last frames agree, the last frame); None after the
        timeout."""
        n, tol = self.s["settle_frames"], self.s["settle_tolerance"]
        seen: list[float] = []
        end = clock.now() + self.s["settle_timeout"]
        while clock.now() < end:
            frame = camera.grab()
            z, _ = acoustic.track_sphere(frame.image, frame.pixel_size)
            if not np.isfinite(z):
                raise RunFailed(f"{ctx.instruments.describe('camera')}: no sphere in the image")
            seen.append(z)
            if len(seen) >= n and max(seen[-n:]) - min(seen[-n:]) <= tol:
                return float(np.mean(seen[-n:])), frame
            ctx.checkpoint()
            clock.sleep(0.005)
        return None, None

    def _pressure(self, ctx, daq, mic) -> tuple[float, float]:
        """(mean time, mean pressure in Pa) of ``microphone_samples`` samples; a non-finite
        sample is a fault of the run (the engine's rule, through the pressure stream)."""
        rate, count = self.s["microphone_rate"], self.s["microphone_samples"]
        values, times = [], []
        with blocks(ctx, daq, rate, count, count) as it:
            for t, data in it:
                values.append(mic.to_pressure(data[mic.channel]))
                times.append(t)
        p = np.concatenate(values)
        t = np.concatenate(times)
        if not np.isfinite(p).all():
            ctx.record_block("pressure", t, p)          # the engine faults on the bad sample
            raise RunFailed(f"{ctx.instruments.describe('microphone')}: non-finite pressure")
        return float(np.mean(t)), float(np.mean(p))

    def _move(self, ctx, stage, target: float) -> None:
        """To ``target`` at ``velocity`` in segments of at most ``max_blind_travel`` past the
        last reading, with a timeout (protocols/motion.bounded_move); the stage is read every
        loop and nothing is recorded (the ``stage`` stream holds the equilibria only)."""
        bounded_move(ctx, stage, target, self.s["velocity"], self.s["max_blind_travel"],
                     Approach(streams=(), position_stream=""))

    def _check_drive(self, ctx, gen, frequency, vpp) -> None:
        """Read the generator back (FREQ?, VOLT?, OUTP?): what was set must be what it holds."""
        f, a, on = gen.frequency(), gen.amplitude(), gen.output_on()
        who = ctx.instruments.describe("generator")
        if abs(f - frequency) > 1e-6 * frequency or abs(a - vpp) > 1e-3 * vpp or not on:
            raise RunFailed(f"{who}: holds {f:.7g} Hz, {a:.6g} Vpp, output {'on' if on else 'off'}; "
                            f"set {frequency:.7g} Hz, {vpp:.6g} Vpp, output on")
        ctx.event(EventKind.DRIVE, detail=f"{who}: sine on, {a:.6g} Vpp", value=f, units="Hz")

    def _no_field(self, ctx, gen, p) -> None:
        if p < self.s["min_pressure"]:
            on = gen.output_on()
            raise RunFailed(f"{ctx.instruments.describe('microphone')} reads {p:.3g} Pa (< {self.s['min_pressure']:g} "
                            f"Pa) with {ctx.instruments.describe('generator')} output {'on' if on else 'OFF'}: "
                            "no acoustic field, no levitation force (amplifier, transducer or generator off?)")

    def _set_pressure(self, ctx, daq, mic, gen) -> float:
        """Scale the amplitude until the microphone reads ``pressure`` (p is linear in V)."""
        f, vpp = self.s["drive_frequency"], self.s["drive_amplitude"]
        target, tol = self.s["pressure"], self.s["pressure_tolerance"]
        _, p = self._pressure(ctx, daq, mic)
        self._no_field(ctx, gen, p)
        for _ in range(5):
            if not target or abs(p / target - 1.0) <= tol:
                break
            vpp = float(f"{vpp * target / p:.4g}")        # the 33220A's amplitude resolution: 4 digits
            if vpp > self.s["max_drive_amplitude"]:
                raise RunFailed(f"the pressure {target:g} Pa needs {vpp:.4g} Vpp, beyond max_drive_amplitude "
                                f"{self.s['max_drive_amplitude']:g} Vpp (microphone reads {p:.4g} Pa)")
            try:
                gen.set_amplitude(vpp)
            except LimitError as exc:
                raise RunFailed(f"the pressure {target:g} Pa cannot be set: {exc}") from None
            self._check_drive(ctx, gen, f, vpp)
            _, p = self._pressure(ctx, daq, mic)
            self._no_field(ctx, gen, p)
        else:
            raise RunFailed(f"the microphone reads {p:.4g} Pa after 5 amplitude steps, not {target:g} Pa")
        ctx.event(EventKind.PRESSURE, detail=f"set at {vpp:.6g} Vpp", value=p, units="Pa")
        return p

    def _base(self, ctx, stage, las):
        """(stage position, base sensor reading or None)."""
        return stage.position(), (las.read() if las is not None else None)

    # --- run ------------------------------------------------------------------------------
    def run(self, ctx) -> None:
        b = _Bench(stage=ctx.role("stage", Positioner), camera=ctx.role("camera", Camera),
                   daq=ctx.role("daq", BufferedInput), gen=ctx.role("generator", WaveformState),
                   mic=ctx.role("microphone", Microphone),
                   las=ctx.role("base_sensor", DisplacementSensor, required=False),
                   half_range=0.995 * self.s["base_sensor_range"] / 2)   # at full scale the output saturates
        if b.las is None:
            ctx.event(EventKind.BASE_SENSOR, detail="no base_sensor role: the wire base position is the stage's")
        prepare_stage(ctx, b.stage, "the wire base stage")
        self._plumb(ctx, b)
        self._drive_on(ctx, b)
        self._move(ctx, b.stage, self.s["start"])
        self._sweep(ctx, b)
        b.gen.output(False)
        ctx.event(EventKind.DRIVE_OFF, detail=f"{ctx.instruments.describe('generator')}: output off")
        ctx.progress(1, 1, "steps")

    def _plumb(self, ctx, b: _Bench) -> None:
        """With the generator's output off the wire hangs plumb: the base offset in the
        levitator frame from the sphere's position at ``plumb_position``."""
        b.gen.output(False)
        ctx.event(EventKind.DRIVE_OFF,
                  detail=f"{ctx.instruments.describe('generator')}: output off for the plumb reading")
        self._move(ctx, b.stage, self.s["plumb_position"])
        z_plumb, _ = self._settle(ctx, b.camera)
        if z_plumb is None:
            raise RunFailed("the sphere did not come to rest with the levitator off")
        b.st0, b.las0 = self._base(ctx, b.stage, b.las)
        if b.las0 is not None and abs(b.las0) >= b.half_range:
            raise RunFailed(f"{ctx.instruments.describe('base_sensor')} reads {b.las0 * 1e3:.4g} mm at the plumb "
                            f"position, beyond its +-{b.half_range * 1e3:g} mm: mount it mid-range there")
        b.offset = z_plumb - b.st0
        ctx.event(EventKind.PLUMB, detail="base offset in the levitator frame (stage)", value=b.offset, units="m")
        ctx.event(EventKind.PLUMB_SPHERE, detail="sphere position at the plumb reading (camera)", value=z_plumb,
                  units="m")
        if b.las0 is not None:
            ctx.event(EventKind.PLUMB_SENSOR, detail="base sensor offset in the levitator frame",
                      value=z_plumb - b.las0, units="m")

    def _drive_on(self, ctx, b: _Bench) -> None:
        frequency = self.s["drive_frequency"]
        try:
            ctx.role("generator", Waveform).sine(frequency, self.s["drive_amplitude"])   # limits first
        except LimitError as exc:
            raise RunFailed(f"the drive is refused before any output: {exc}") from None
        self._check_drive(ctx, b.gen, frequency, self.s["drive_amplitude"])
        self._set_pressure(ctx, b.daq, b.mic, b.gen)

    def _sweep(self, ctx, b: _Bench) -> None:
        """The forward leg from ``start`` towards ``stop`` and, with ``return_sweep``, the leg
        back; a leg ends at a jump of the sphere or beyond the wire's linear range."""
        start, stop, step = self.s["start"], self.s["stop"], self.s["step"]
        legs = [(start, stop, 1.0 if stop > start else -1.0)]
        i = 0
        for leg, (a, end, sign) in enumerate(legs):
            ctx.event(EventKind.LEG, leg, "forward" if leg == 0 else "back")
            targets = np.arange(a, end + sign * step * 0.5, sign * step)
            for target in targets:
                ctx.progress(i, len(targets) * len(legs), "steps")
                self._move(ctx, b.stage, float(target))
                z, frame = self._settle(ctx, b.camera)
                if z is None:
                    ctx.event(EventKind.UNSETTLED, i, "the sphere is not still", value=float(target), units="m")
                    b.z_prev = None           # the next point is not compared across the gap
                    continue
                ended = self._point(ctx, b, i, z, frame)
                i += 1
                if ended:
                    break
            if leg == 0 and self.s["return_sweep"]:
                here = b.stage.position()
                legs.append((here - sign * step, start, -sign))

    def _point(self, ctx, b: _Bench, i: int, z: float, frame) -> bool:
        """One equilibrium recorded: the base (sensor, else stage), delta, the pressure, a frame
        now and then. True when the leg ends here (a jump, or |delta| beyond delta_max)."""
        st, x = self._base(ctx, b.stage, b.las)
        # the sensor read at the plumb (las0) whenever it reads now (x): None only without one
        if x is not None and b.las0 is not None and abs(x) < b.half_range:
            base = x - b.las0 + b.st0             # the sensor, referred to the stage at the plumb
            if b.out_of_range:
                ctx.event(EventKind.BASE_SENSOR_RANGE, i, "base sensor back in range", value=x, units="m")
            b.out_of_range = False
        else:
            base = st
            if x is not None and not b.out_of_range:
                ctx.event(EventKind.BASE_SENSOR_RANGE, i, "base sensor beyond its range: the stage's position",
                          value=x, units="m")
                b.out_of_range = True
        delta = z - (base + b.offset)
        t, p = self._pressure(ctx, b.daq, b.mic)
        self._no_field(ctx, b.gen, p)
        ctx.record("stage", t, st)
        if x is not None:
            ctx.record("base_sensor", t, x)
        for stream, value in (("base", base), ("sphere", z), ("delta", delta), ("pressure", p)):
            ctx.record(stream, t, value)
        if self.s["frame_every"] and i % self.s["frame_every"] == 0:
            ctx.record_frame("camera", frame)
            ctx.event(EventKind.FRAME, i, "equilibrium frame (value: nominal pixel size)", value=frame.pixel_size,
                      units="m")
        jumped = b.z_prev is not None and abs(z - b.z_prev) > self.s["jump"]
        if jumped:
            ctx.event(EventKind.JUMP, i, "the sphere jumped across an unstable zone", value=b.z_prev, units="m")
            ctx.event(EventKind.JUMP_END, i, "landed", value=z, units="m")
        b.z_prev = z
        if abs(delta) > self.s["delta_max"]:
            ctx.event(EventKind.LINEAR_RANGE, i + 1, "|delta| beyond the linear range", value=delta, units="m")
            return True
        return jumped

    def hold(self, ctx):
        ctx.role("stage", Positioner).halt()

    @staticmethod
    def analyze(run) -> dict:
        return acoustic.analyze_run(run)

    @staticmethod
    def summary(r: dict) -> str:
        return (f"{r['points']} equilibria, max |F_ac| {r['max_acoustic_force'] * 1e6:.3g} uN, fitted amplitude "
                f"{r['fitted_force_amplitude'] * 1e6:.3g} uN (model {r['model_force_amplitude'] * 1e6:.3g} uN at "
                f"{r['pressure']:.4g} Pa, C(ka) {r['finite_size_factor']:.3f})\n"
                f"stable positions {', '.join(f'{x * 1e3:.3f}' for x in r['stable_positions'])} mm; "
                f"k_wire {r['wire_stiffness']:.4g} N/m, "
                f"wire-weight correction {100 * r['wire_weight_correction']:.2f} %; "
                f"{r['jumps']} jump(s)")


@dataclass
class _Bench:
    """The run's instruments and what the plumb reading fixed (the base offset, the stage and
    sensor readings there), and the sweep's running state."""
    stage: Positioner
    camera: Camera
    daq: BufferedInput
    gen: WaveformState
    mic: Microphone
    las: DisplacementSensor | None      # optional role: without it the stage gives the base
    half_range: float
    st0: float = 0.0
    las0: float | None = None
    offset: float = 0.0
    z_prev: float | None = None
    out_of_range: bool = False
