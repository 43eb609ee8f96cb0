"""Harmonic response of a pinned bridge (Lambert 2010, sec. 5.2.2, 4.3.4, appendix E): the top pad on a
piezo driven sinusoidally, its displacement read by the LK-G (analog output) and the force
on the bottom pad by the FT-S270, both on one buffered input so they share a time base. A
log-spaced frequency sweep; every drive is checked against the piezo's limits before the
first output; per frequency a few settling cycles, then a record long enough for the fit.
"""
from __future__ import annotations

import math

import numpy as np

from capillab.analysis import figures, harmonic
from capillab.analysis.events import EventKind
from capillab.daq.errors import ConfigError, RunFailed
from capillab.daq.settings import Setting
from capillab.drivers.errors import LimitError
from capillab.drivers.interfaces import (
    BufferedInput,
    Camera,
    ChannelDisplacementSensor,
    ChannelForceSensor,
    HarmonicDrive,
    Tareable,
)
from capillab.quantities import QuantityError, to_int

from .acquire import blocks, guarded_force
from .base import LivePlot, Protocol, Views


def parse_frequencies(text: str) -> list[float]:
    """The sweep's frequencies (Hz): ``start:stop:count`` log-spaced or a comma list, each a
    number with its unit (``1kHz``) or bare Hz, as the setting declares (``each="Hz"``); a
    ConfigError naming ``settings.frequencies``."""
    from capillab.daq.units import parse_quantity

    where, s = "settings.frequencies", str(text)
    parts = s.split(":")
    if ":" in s and len(parts) != 3:
        raise ConfigError(f"{where}: give start:stop:count (log) or a comma list, got {s!r}")
    values = [parse_quantity(p.strip(), "Hz", where) for p in (parts[:2] if ":" in s else s.split(","))]
    if min(values) <= 0:
        raise ConfigError(f"{where}: frequencies must be positive, got {s!r}")
    if ":" not in s:
        return values
    try:
        count = to_int(parts[2].strip())
    except QuantityError:
        raise ConfigError(f"{where}: count in {s!r} must be an integer") from None
    if count < 1:
        raise ConfigError(f"{where}: count must be at least 1, got {count}")
    return [float(f) for f in np.logspace(math.log10(values[0]), math.log10(values[1]), count)]


def _live_plot_options(settings: dict) -> dict:
    """The live gain-and-phase plot's frequencies from the settings; none while they are invalid
    (the form marks them)."""
    try:
        return {"frequencies": parse_frequencies(settings.get("frequencies", "1:1000:7"))}
    except ConfigError:
        return {"frequencies": []}


class Harmonic(Protocol):
    NAME = "harmonic"
    VIEWS = Views(nexus_plot=("gain", "frequencies"),
                  live_plot=LivePlot("gain-phase", "gain and phase", options=_live_plot_options),
                  camera=("bridge", True), figures=figures.harmonic_figures, headline="bode")
    BENCH = "harmonic"
    SETTINGS = {
        "frequencies": Setting("1:1000:7", kind=str, each="Hz", gt=0,
                               help="start:stop:count (log-spaced, Hz) or f1,f2,..."),
        "stroke": Setting(1e-6, "m", gt=0, help="peak-to-peak stroke of the top pad"),
        "mean_stroke": Setting(-1.0, "m", help="centre of the drive on the stack (negative: the "
                                              "middle of the stack's stroke, where the gap was set)"),
        "cycles": Setting(10, kind=int, ge=1, help="least number of recorded cycles per frequency"),
        "min_duration": Setting(0.5, "s", ge=0, help="least record length per frequency"),
        "settle_cycles": Setting(3, kind=int, ge=0, help="cycles left to settle before recording"),
        "samples_per_period": Setting(50, kind=int, ge=2, help="sampling rate = this x frequency (2 kS/s to 100 kS/s)"),
    }
    STREAMS = {"displacement": "m", "force": "N"}
    SOURCES = {"displacement": "displacement", "force": "force"}
    ROLES = {"piezo": (HarmonicDrive,), "daq": (BufferedInput,),
             "displacement": (ChannelDisplacementSensor,), "force": (ChannelForceSensor,)}
    OPTIONAL_ROLES = {"camera": (Camera,)}

    def __init__(self, settings: dict):
        self.s = settings
        self.freqs = parse_frequencies(settings["frequencies"])

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """The sweep's frequencies readable and positive (the stroke's range is its schema's)."""
        try:
            parse_frequencies(settings["frequencies"])
        except ConfigError as exc:
            return list(exc.problems)
        return []

    def images(self, bench_config) -> dict | None:
        if "camera" not in (bench_config.get("roles") or {}):
            return None
        size = bench_config["instruments"][bench_config["roles"]["camera"]].get("frame_size", [768, 1024])
        return {"camera": tuple(size)}

    def run(self, ctx) -> None:
        piezo = ctx.role("piezo", HarmonicDrive)
        daq = ctx.role("daq", BufferedInput)
        disp = ctx.role("displacement", ChannelDisplacementSensor)
        force = ctx.role("force", ChannelForceSensor)
        self.centre = self.s["mean_stroke"] if self.s["mean_stroke"] >= 0 else piezo.default_centre
        try:
            plans = [piezo.plan_sine(f, self.s["stroke"], self.centre) for f in self.freqs]
        except LimitError as exc:
            raise RunFailed(f"the sweep is refused before any output: {exc}") from None
        ctx.event(EventKind.STEP, detail=f"{len(self.freqs)} frequencies {self.freqs[0]:g}-{self.freqs[-1]:g} Hz, "
                                 f"stroke {self.s['stroke'] * 1e6:g} um; "
                                 f"max f_max {min(p['f_max'] for p in plans):.4g} Hz")
        if isinstance(force, Tareable):
            force.tare()
        camera = ctx.role("camera", Camera, required=False)
        if camera is not None:
            ctx.prompt("dry pads: take the reference image before dispensing", action="dry")
            ctx.record_frame("camera", camera.grab())
            ctx.event(EventKind.REFERENCE_FRAME)
            ctx.prompt("dispense the liquid between the pads", action="wet")
        for i, f in enumerate(self.freqs):
            ctx.progress(i, len(self.freqs), "frequencies")
            piezo.sine(f, self.s["stroke"], self.centre)
            ctx.sleep(self.s["settle_cycles"] / f)
            rate = min(max(self.s["samples_per_period"] * f, 2000.0), 100e3)
            duration = max(self.s["cycles"] / f, self.s["min_duration"])
            n_total = int(round(rate * duration))
            block = max(1, min(n_total, int(rate / 10)))
            if camera is not None:
                ctx.record_frame("camera", camera.grab())
            ctx.event(EventKind.FREQUENCY, i, f"{f:.6g} Hz at {rate:g} S/s")
            with blocks(ctx, daq, rate, n_total, block) as it:
                for t, data in it:
                    F = guarded_force(ctx, force, data)
                    ctx.record_block("displacement", t, disp.to_displacement(data[disp.channel]))
                    ctx.record_block("force", t, F)
            ctx.event(EventKind.FREQUENCY_END, i)
        piezo.stop()
        ctx.progress(len(self.freqs), len(self.freqs), "frequencies")

    def plan(self) -> list[float]:
        """Per frequency: the settling cycles and the record (at least ``min_duration``)."""
        s = self.s
        return [s["settle_cycles"] / f + max(s["cycles"] / f, s["min_duration"]) for f in self.freqs]

    def hold(self, ctx):
        ctx.role("piezo").stop()

    @staticmethod
    def analyze(run) -> dict:
        return harmonic.analyze_run(run)

    @staticmethod
    def summary(r: dict) -> str:
        lines = [f"{'f (Hz)':>10} {'|H| (N/m)':>12} {'phase (deg)':>12} {'regime':>7}"]
        for f, g, p, reg in zip(r["frequencies"], r["gain"], r["phase"], r["regimes"]):
            lines.append(f"{f:>10.4g} {g:>12.4g} {p:>12.2f} {reg:>7}")
        lines.append(f"k = {r['stiffness']:.4g} +- {r['stiffness_std']:.2g} N/m, b = {r['damping']:.4g} +- "
                     f"{r['damping_std']:.2g} N s/m, m = {r['mass']:.4g} +- {r['mass_std']:.2g} kg")
        if "model_stiffness" in r:
            lines.append(f"model: k = {r['model_stiffness']:.4g} N/m, b = {r['model_damping']:.4g} N s/m, "
                         f"m = {r['model_mass']:.4g} kg")
        return "\n".join(lines)


PROTOCOL = Harmonic
