"""The world of the watch shock-absorber bench (Lambert 2010, sec. 5.6, figures 5.26-5.33, Table 5.1).

A pivot sits on a two-axis flexure (two serial pairs of parallel cantilevered beams, figure
5.24/5.26); its tip deflections along z and x are read by two Keyence LC-2440 lasers (analog
outputs on one buffered input). The shock absorber (block, jewel-setting, preloaded spring) rides
on two stage axes (the Sysmelec robot of figure 5.26: here two C-863/M-126 axes): ``stage_z``
pushes the setting axially against the pivot, ``stage_x`` radially. The physics is the world's
own, quasi-static and rate-independent, evaluated at every stage command and every reading:

- each flexure axis is a linear spring k with a small play (a Prandtl play operator of width
  h on the tip displacement: the "hysteresis of about 2 um" of figure 5.28);
- the setting slides in the block against Coulomb friction F_f (equal static and kinetic
  friction: it sticks while |F - R(u)| <= F_f and slides otherwise; no sawtooth) and is pushed
  back by the spring's characteristic R(u): axially R = F0 + k_s u on a hard seat (u >= 0;
  the preload F0 makes the vertical segment of figure 5.30); radially
  R = min(k_c u, F0) + k_s u, a centring cone of width u_c whose restoring force falls below
  the friction near the centre, so the setting does not come back exactly after a shock (the
  recentring error is R^-1(F_f)); a hard stop at u_max takes every force beyond;
- the contact: the gap d + u - z >= 0 with z = stage - s0 (s0 the stage position of
  zero-force contact, unknown to the protocol); in contact the force F solves
  d(F_ext + F) + u(F) = z (both monotone in F: bisection);
- the readings: z laser d_z + c_xz d_x (parasitic motion, Henein), x laser d_x + c_zx d_z +
  r(d_z) (its spot scans the roughness r of the reflecting surface when the tip moves along z,
  sec. 5.6.5; none in the other direction, "the reflecting surface of laser z is fixed"),
  plus white noise; volts = (reading + standoff) / scale.

ASSUMPTIONS
| item | value | why |
|------|-------|-----|
| k_z, k_x | 16.6, 12.1 kN/m, 2 % spread | Table 5.1; the spread is a beam thickness tolerance |
| play h | 2 um (z), 1.5 um (x) | "hysteresis is limited to about 2 um" (fig. 5.28) |
| parasitic c_zx, c_xz | 3 %, 2 % | "largest parasitic signal 20 um" over a few hundred um (sec. 5.6.5) |
| roughness (slip gauge) | 0.5 um rms, 30 um correlation | sec. 5.6.5 compares surfaces; not quantified |
| laser noise | 0.2 um rms per sample | LC-2440 resolution (Keyence LC-2400 series, 0.2 um) |
| axial spring | F0 0.35 N, k_s 8 kN/m, F_f 30 mN, travel 40 um | values are confidential (sec. 5.6.7); chosen so one um of laser is a few % of the threshold |
| radial spring | F0 0.2 N, k_s 5 kN/m, F_f 60 mN, u_c 3 um, travel 30 um | idem; u_c is the centring cone's width |
| friction | Coulomb, static = kinetic | the stick/slip switch gives the hysteresis; no sawtooth |
| initial setting position | centred (u = 0) | the recentring error is measured from the first contact |
| contact positions s0 | 1.0 mm on both stages, +-20 um | the protocol finds them (the unknown offset a, fig. 5.32) |
| calibration masses | hung on the axis under gravity (z up to 0 deg, x after the 90 deg rotation) | sec. 5.6.5 |
"""  # noqa: E501
from __future__ import annotations

import math
import threading
import zlib
from dataclasses import dataclass

import numpy as np

from capillab import clock as _clock

G = 9.81



@dataclass
class ShockWorldConfig:
    k_z: float = 16.6e3
    k_x: float = 12.1e3
    play_z: float = 2e-6
    play_x: float = 1.5e-6
    cross_zx: float = 0.03           # x reading per unit of z deflection
    cross_xz: float = 0.02           # z reading per unit of x deflection
    roughness_rms: float = 0.5e-6
    roughness_length: float = 30e-6
    noise: float = 0.2e-6
    axial_preload: float = 0.35
    axial_stiffness: float = 8e3
    axial_friction: float = 0.03
    axial_travel: float = 40e-6
    radial_preload: float = 0.2
    radial_stiffness: float = 5e3
    radial_friction: float = 0.06
    radial_centring: float = 3e-6
    radial_travel: float = 30e-6
    contact_z: float = 1.0e-3
    contact_x: float = 1.0e-3
    standoff: float = 0.5e-3         # laser zero to the target (read as an offset)
    scale: float = 0.3e-3            # LC-2440 analog output, m/V


def _draw(seed: int, name: str, nominal: float, spread: float, truth: dict, absolute: bool = False) -> float:
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    z = float(np.clip(rng.standard_normal(), -2.5, 2.5))
    true = nominal + spread * z if absolute else nominal * (1.0 + spread * z)
    truth[name] = {"nominal": nominal, "true": true}
    return true


class Setting:
    """The jewel-setting along one direction: spring characteristic R(u), Coulomb friction,
    travel [u_min, u_max] (a hard seat or a symmetric cone), state u."""

    def __init__(self, preload, stiffness, friction, travel, centring=None):
        self.F0, self.ks, self.Ff, self.travel = preload, stiffness, friction, travel
        self.centring = centring                     # None: a hard seat at u = 0 (axial)
        self.kc = None if centring is None else preload / centring
        self.u = 0.0

    @property
    def u_min(self) -> float:
        return 0.0 if self.centring is None else -self.travel

    def restoring(self, u: float) -> float:
        """R(u), the spring's push on the setting towards its rest (for u > 0)."""
        if self.centring is None:
            return self.F0 + self.ks * u
        s = 1.0 if u >= 0 else -1.0
        return s * (min(self.kc * abs(u), self.F0) + self.ks * abs(u))

    def position_for(self, f: float) -> float:
        """R^-1(f): where the spring balances f, within the travel (the stops take the rest)."""
        if self.centring is None:
            u = max(0.0, (f - self.F0) / self.ks)
        else:
            a = abs(f)
            u = a / (self.kc + self.ks) if a <= self.F0 + self.ks * self.centring else (a - self.F0) / self.ks
            u = math.copysign(u, f)
        return min(max(u, self.u_min), self.travel)

    def after(self, force: float) -> float:
        """The setting's position once the pivot pushes with ``force`` (>= 0): it sticks unless
        the net push beats the friction."""
        lo, hi = self.position_for(force - self.Ff), self.position_for(force + self.Ff)
        return min(max(self.u, lo), hi)

    def recentring_error(self) -> float:
        return self.position_for(self.Ff) if self.centring is not None else 0.0


class FlexureAxis:
    """One axis of the flexure: spring k with a play of width h on the tip displacement."""

    def __init__(self, k, play):
        self.k, self.h = k, play
        self.p = 0.0

    def deflection(self, force: float) -> float:
        y = force / self.k
        return min(max(self.p, y - self.h / 2), y + self.h / 2)


class Contact:
    """The pivot on one flexure axis against the setting moved by one stage axis."""

    def __init__(self, flexure: FlexureAxis, setting: Setting, stage, s0: float):
        self.flexure, self.setting, self.stage, self.s0 = flexure, setting, stage, s0
        self.force = 0.0
        self.external = 0.0
        self._solved: tuple[float, float] | None = None   # (z, external) of the last solve

    def update(self, t: float) -> None:
        z = self.stage.position(t) - self.s0
        if self._solved == (z, self.external):
            return       # at rest in the equilibrium already found: the play and friction hold it
        fx, st = self.flexure, self.setting
        if fx.deflection(self.external) + st.after(0.0) >= z:
            force = 0.0
        else:
            reach = self._reach()
            lo, hi = 0.0, fx.k * (z + st.travel + fx.h + 1e-6) + abs(self.external)
            for _ in range(64):
                mid = 0.5 * (lo + hi)
                if reach(mid) < z:
                    lo = mid
                else:
                    hi = mid
            force = hi
        fx.p = fx.deflection(self.external + force)
        st.u = st.after(force)
        self.force = force
        self._solved = (z, self.external)


    def _reach(self):
        """force -> fx.deflection(external + force) + st.after(force) with the flexure's and
        the setting's present state bound once: the same arithmetic as those methods, without
        their calls and lookups (64 bisection steps a sample)."""
        fx, st = self.flexure, self.setting
        k, h, p, external = fx.k, fx.h, fx.p, self.external
        u0, friction, preload, ks = st.u, st.Ff, st.F0, st.ks
        u_min, travel, kc, centring = st.u_min, st.travel, st.kc, st.centring
        copysign = math.copysign

        def position_for(f: float) -> float:
            if centring is None:
                u = max(0.0, (f - preload) / ks)
            else:
                a = abs(f)
                u = a / (kc + ks) if a <= preload + ks * centring else (a - preload) / ks
                u = copysign(u, f)
            return min(max(u, u_min), travel)

        def reach(force: float) -> float:
            y = (external + force) / k
            deflection = min(max(p, y - h / 2), y + h / 2)
            return deflection + min(max(u0, position_for(force - friction)), position_for(force + friction))
        return reach


class Roughness:
    """A random surface profile r(s): a sum of sines, rms ``rms``, correlation ``length``."""

    def __init__(self, rng, rms: float, length: float, n: int = 24):
        self.k = rng.uniform(0.2, 2.0, n) * 2 * math.pi / length
        self.phase = rng.uniform(0, 2 * math.pi, n)
        self.a = rms * math.sqrt(2.0 / n)

    def __call__(self, s):
        return self.a * np.sin(np.multiply.outer(np.atleast_1d(s), self.k) + self.phase).sum(axis=-1)


class ShockWorld:
    def __init__(self, cfg: ShockWorldConfig, stage_z, stage_x, seed: int = 20100607):
        self.cfg, self.seed = cfg, seed
        parts: dict = {}
        self.parts = parts
        c = cfg
        self.flex_z = FlexureAxis(_draw(seed, "k_z", c.k_z, 0.02, parts), _draw(seed, "play_z", c.play_z, 0.1, parts))
        self.flex_x = FlexureAxis(_draw(seed, "k_x", c.k_x, 0.02, parts), _draw(seed, "play_x", c.play_x, 0.1, parts))
        self.c_zx = _draw(seed, "cross_zx", c.cross_zx, 0.2, parts)
        self.c_xz = _draw(seed, "cross_xz", c.cross_xz, 0.2, parts)
        axial = Setting(_draw(seed, "axial_preload", c.axial_preload, 0.1, parts),
                        _draw(seed, "axial_stiffness", c.axial_stiffness, 0.1, parts),
                        _draw(seed, "axial_friction", c.axial_friction, 0.15, parts), c.axial_travel)
        radial = Setting(_draw(seed, "radial_preload", c.radial_preload, 0.1, parts),
                         _draw(seed, "radial_stiffness", c.radial_stiffness, 0.1, parts),
                         _draw(seed, "radial_friction", c.radial_friction, 0.15, parts), c.radial_travel,
                         centring=c.radial_centring)
        self.axial = Contact(self.flex_z, axial, stage_z,
                             _draw(seed, "contact_z", c.contact_z, 20e-6, parts, absolute=True))
        self.radial = Contact(self.flex_x, radial, stage_x,
                              _draw(seed, "contact_x", c.contact_x, 20e-6, parts, absolute=True))
        rng = np.random.default_rng([seed, 51])
        self.roughness = Roughness(rng, c.roughness_rms, c.roughness_length)
        self.rng = np.random.default_rng([seed, 52])
        self.gravity_axis = "z"
        self.mass = 0.0
        self._lock = threading.Lock()
        self.t = _clock.now()
        self.advance()

    # --- physics --------------------------------------------------------------------------
    def advance(self) -> None:
        with self._lock:
            self.t = _clock.now()
            self.axial.update(self.t)
            self.radial.update(self.t)

    def deflections(self) -> tuple[float, float]:
        """True tip displacements (d_z, d_x), m."""
        self.advance()
        return self.flex_z.p, self.flex_x.p

    def readings(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        dz, dx = self.deflections()
        c = self.cfg
        rz = dz + self.c_xz * dx + self.rng.normal(0.0, c.noise, n)
        rx = dx + self.c_zx * dz + float(self.roughness(dz)[0]) + self.rng.normal(0.0, c.noise, n)
        return rz, rx

    def volts_z(self, t) -> np.ndarray:
        return (self.readings(len(t))[0] + self.cfg.standoff) / self.cfg.scale

    def volts_x(self, t) -> np.ndarray:
        return (self.readings(len(t))[1] + self.cfg.standoff) / self.cfg.scale

    # --- operator actions -----------------------------------------------------------------
    def _apply_mass(self) -> None:
        f = self.mass * G
        self.axial.external = f if self.gravity_axis == "z" else 0.0
        self.radial.external = f if self.gravity_axis == "x" else 0.0
        self.advance()

    def hang_mass(self, mass: float = 0.0) -> None:
        if not mass >= 0:
            raise ValueError(f"a mass cannot be {mass}")
        self.mass = float(mass)
        self._apply_mass()

    def rotate_bench(self, angle: float = 0.0) -> None:
        """90 deg puts the flexure's x axis along gravity (sec. 5.6.5); 0 deg back."""
        self.gravity_axis = "x" if abs(angle - 90.0) < 1.0 else "z"
        self._apply_mass()

    # --- truth ----------------------------------------------------------------------------
    @property
    def truth(self) -> dict:
        a, r = self.axial.setting, self.radial.setting
        return {
            "method": "quasi-static play operators: flexure play, Coulomb-friction setting on a preloaded "
                      "spring (axial seat, radial centring cone), contact solved by bisection",
            "stiffness_z": self.flex_z.k, "stiffness_x": self.flex_x.k,
            "hysteresis_z": self.flex_z.h, "hysteresis_x": self.flex_x.h,
            "cross_talk_zx": self.c_zx, "cross_talk_xz": self.c_xz,
            "threshold_force_axial": a.F0 + a.Ff, "threshold_force_radial": r.F0 + r.Ff,
            "stiffness_axial": a.ks, "stiffness_radial": r.ks,
            "hysteresis_axial": 2 * a.Ff, "hysteresis_radial": 2 * r.Ff,
            "preload_axial": a.F0, "preload_radial": r.F0,
            "friction_axial": a.Ff, "friction_radial": r.Ff,
            "recentering_error": r.recentring_error(), "recentering_error_axial": a.recentring_error(),
            "contact_position_z": self.axial.s0, "contact_position_x": self.radial.s0,
            "setting_position_axial": a.u, "setting_position_radial": r.u,
            "seed": self.seed, "parts": self.parts,
        }
