"""The physical world of the harmonic-response bench (seed 5.2.2, 4.3.4, appendix E).

A pinned bridge between two circular pads: the top pad rides on a piezo stack driven by a
function generator through an amplifier; the bottom pad sits on the FT-S270. The world
computes, for any instants, the top-pad stroke from the generator's live state and the
force on the bottom pad: the static bridge force from a table of exact pinned solutions
(analysis.pinned) over the gap, plus the squeeze-film damping b(h) h' (4.45) and the
inertia m(h) h'' (4.46), with h' and h'' taken by central finite differences in time (the
analysis side fits in the frequency domain). Its truth is the slope of that table at the
rest gap and b, m at the rest gap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from capillab.analysis import axial_dynamics, liquids, pinned


@dataclass
class HarmonicWorldConfig:
    pad_radius: float = 0.75e-3
    gap: float = 0.25e-3
    volume: float | None = None          # default: the cylinder pi r^2 h
    liquid: str = "R47V500"
    amp_gain: float = 10.0
    stroke_per_volt: float = 0.15e-6
    mean_stroke: float = 7.5e-6          # the drive's centre, where the gap equals ``gap``
    seed: int = 21


class HarmonicWorld:
    def __init__(self, cfg: HarmonicWorldConfig, generator):
        self.cfg = cfg
        self.gen = generator
        self.liquid = liquids.liquid(cfg.liquid)
        self.volume = cfg.volume or math.pi * cfg.pad_radius ** 2 * cfg.gap
        g = self.liquid.surface_tension
        h = cfg.gap * np.linspace(0.97, 1.03, 25)
        self.table_gap = h
        self.table_force = np.array([s.force for s in pinned.force_curve(cfg.pad_radius, h, self.volume, g)])
        # the world's own stiffness: slope of its table at the rest gap (force on the bottom
        # pad is minus the force on the top pad)
        self._poly = np.polyfit(h - cfg.gap, -self.table_force, 3)
        self.k = float(self._poly[-2])
        self.b = axial_dynamics.damping_coefficient(cfg.pad_radius, cfg.gap, self.liquid.viscosity)
        self.m = axial_dynamics.equivalent_mass(cfg.pad_radius, cfg.gap, self.volume, self.liquid.density)
        self.truth = {"stiffness": self.k, "damping": self.b, "mass": self.m, "gap": cfg.gap,
                      "volume": self.volume, "pad_radius": cfg.pad_radius}

    camera = None

    def dry(self):
        """Before dispensing: the camera sees the dry pads (operator step)."""
        if self.camera is not None:
            self.camera.set_view("dry")

    def wet(self):
        if self.camera is not None:
            self.camera.set_view("wet")

    def stroke(self, t):
        return self.cfg.stroke_per_volt * self.cfg.amp_gain * self.gen.voltage(t)

    def gap_at(self, t):
        """The drive's centre (``mean_stroke``) puts the gap at its rest value."""
        return self.cfg.gap + self.stroke(t) - self.cfg.mean_stroke

    def bottom_force(self, t):
        """Force of the bridge on the bottom pad along +z at instants t (vectorised)."""
        t = np.asarray(t, dtype=float)
        dt = 1e-6
        h0, hp, hm = self.gap_at(t), self.gap_at(t + dt), self.gap_at(t - dt)
        v = (hp - hm) / (2 * dt)
        a = (hp - 2 * h0 + hm) / (dt * dt)
        static = np.polyval(self._poly, h0 - self.cfg.gap)
        rest = self._poly[-1]
        b = self.b * (self.cfg.gap / h0) ** 3
        m = self.m * (self.cfg.gap / h0) ** 2
        return static - rest + b * v + m * a


def camera_profile(world: "HarmonicWorld", pixel_size: float):
    """The pinned bridge at the rest gap as the camera sees it: (z, r) in px, and the truth
    (gap, volume, and the apparent contact angles at the pad edges)."""
    from scipy.interpolate import BarycentricInterpolator

    cfg = world.cfg
    sol = pinned.solve_bridge(cfg.pad_radius, cfg.gap, world.volume, world.liquid.surface_tension)
    interp = BarycentricInterpolator(sol.z, sol.r)        # exact on the Chebyshev nodes
    z = np.linspace(0.0, cfg.gap, 2000)
    r = interp(z)
    truth = {"gap": cfg.gap / pixel_size, "volume": world.volume / pixel_size ** 3,
             "theta_top": math.degrees(sol.contact_angle_top), "theta_bottom": math.degrees(sol.contact_angle_bottom)}
    return z / pixel_size, r / pixel_size, truth
