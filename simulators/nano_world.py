"""The world of the nanonewton bench (Lambert 2010, sec. 5.4, 4.4.1): an AFM cantilever over a
mica substrate that a P-528 nanopositioner raises towards the tip, read by an optical lever,
inside the environmental box of simulators.humidity_sim. Its physics is its own (never
analysis/):

- the cantilever: stiffness k drawn uniformly in the seed's (0.75 - 1.40) k_m around the nominal
  k_m = 0.8 N/m (Lambert 2010 sec. 5.4, footnote 5); first flexural mode at ``resonance`` with
  quality factor ``quality`` in air; thermal motion at the box temperature as an exact
  discrete-time harmonic oscillator whose stationary variance is set by equipartition.
- the optical lever sees the end slope: for the first mode of a clamped-free beam the apparent
  ("virtual") deflection of a statically calibrated lever is x* = x (phi'(L) L / phi(L)) / 1.5,
  and the mode holds 12 / alpha_1^4 of k_B T / k, both computed here from the beam equation
  (alpha_1 the first root of cos a cosh a = -1). This reproduces the 0.817 factor of Butt &
  Jaschke, Nanotechnology 6 (1995) 1.
- the tip: a sphere of ``tip_radius``, or (``tip_shape = "ellipse"``) an ellipsoid of revolution
  with semi-axes ``tip_semi_axes`` = (radial a, axial c), apex curvature radius a^2 / c: the
  seed's tips "have been modeled as elliptical tips" (Lambert 2010 sec. 5.4, footnote 5).
  Meridian x = a sin t, z = c (1 - cos t) above the apex, surface angle atan((c/a) tan t).
  Default: a = 450 nm, c = 1.35 um, the seed's 150 nm apex with an aspect c/a = 3 (assumed: the
  seed gives no semi-axes; the RH slope changes by less than 3 % for c/a from 2 to 30).
- the tip's tilt u to the mica (Lambert 2010 sec. 4.4.1, fig. 4.42): the bench's nominal
  ``tilt_deg`` plus a mounting error drawn uniformly within +-``tilt_error_deg`` (the seed's
  4 deg uncertainty in u: gluing, assembly, the box's alignment); ``truth["tilt_deg"]``.
- the capillary force at contact, for the default tip and contact distance, from Surface
  Evolver minimal surfaces of the tilted tip at the Kelvin pressure, tabulated once in
  simulators/afm_tilted_meniscus.json (tools/afm_tilted_meniscus.py) against |r_K| and u and
  interpolated (bicubic in ln |r_K| and u; beyond the table's r_K the toroid, scaled to meet
  it). Other tips, contact distances or angles use the toroid below, untilted. The analysis
  it tests models an untilted toroid (analysis.nano), so their difference is the minimal
  surface's and the tilt's. After pull-off the bridge keeps the toroid's volume.
- tip-sample forces: van der Waals, F = -A R / (6 (D + D0)^2) (sphere-plane, Hamaker A, cutoff
  D0; Israelachvili, Intermolecular and Surface Forces; R the apex radius of an ellipsoid), and
  a condensed water meniscus. In contact the surfaces are D0 apart (the same contact distance
  as the van der Waals law: D = 0 is contact), so the meniscus spans D + D0 (``contact_gap``,
  default D0) plus the tip's height at its triple line. In contact the meniscus takes the
  curvature of the Kelvin equation, 1/r1 - 1/r2 = 1 / |r_K|,
  r_K = gamma V_m / (R T ln RH) (Lambert 2010, eq. 4.90, 4.91), condensing within milliseconds;
  apart, it keeps its volume and breaks at D_r = (1 + theta/2) V^(1/3) (Lian et al., J. Colloid
  Interface Sci. 161 (1993) 138). The meniscus is a circle in the meridian plane (toroidal
  approximation) and its force is taken at the neck: F = -pi a gamma - pi a^2 gamma / r1.
- the contact is a stiff linear spring (``contact_stiffness``), so the constant-compliance
  slope of a force curve is k_c / (k + k_c) of the true lever sensitivity.
- quasi-static equilibrium (the lever's resonance is far above the stage's speeds): the tip
  sits on the stable branch of D - F(D)/k = s (s the separation of the undeflected tip); when
  the branch ends it jumps (jump-in on approach, pull-off on retract).

Coordinates: the stage position p raises the substrate; s = p_contact - p; the deflection d is
positive away from the substrate; the gap D = s + d.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from capillab import clock as _clock
from capillab.analysis import liquids

from .kinematics import Axis

_HERE = __import__("pathlib").Path(__file__).resolve().parent

K_B = 1.380649e-23
R_GAS = 8.314462618
WATER_MOLAR_MASS = 18.015e-3      # kg/mol


@dataclass
class NanoWorldConfig:
    k_nominal: float = 0.8            # N/m (Lambert 2010 sec. 5.4)
    k_low: float = 0.75               # the seed's range, x k_nominal
    k_high: float = 1.40
    tip_radius: float = 150e-9        # 90 or 150 nm (Lambert 2010 sec. 5.4)
    tip_shape: str = "ellipse"        # or "sphere" (Lambert 2010 sec. 5.4, footnote 5: elliptical tips)
    tip_semi_axes: tuple | None = (450e-9, 1.35e-6)  # (radial, axial) m: apex a^2/c = 150 nm, c/a = 3 (assumed)
    contact_gap: float | None = None  # m between the surfaces in contact; None: the cutoff D0
    theta_tip_deg: float = 0.0
    theta_substrate_deg: float = 0.0
    tilt_deg: float = 0.0             # the tip's tilt u to the mica as the bench sets it (Lambert 2010 fig. 4.42)
    tilt_error_deg: float = 4.0       # its mounting error, drawn in +-this: the seed's 4 deg uncertainty in u
    meniscus_table: str | None = "afm_tilted_meniscus.json"   # Evolver forces; None: the toroid
    liquid: str = "water"
    hamaker: float = 6.5e-20          # J, assumed (silicon/mica across humid air)
    cutoff: float = 0.165e-9          # m, Israelachvili's contact distance
    contact_stiffness: float = 800.0  # N/m
    resonance: float = 10e3           # Hz, assumed
    quality: float = 20.0             # in air, assumed
    sensitivity_nominal: float = 3e7  # V/m (33 nm/V)
    sensitivity_spread: float = 0.08  # alignment changes from day to day
    sum_volts: float = 4.2
    sum_reference: float = 5.0
    diff_offset: float = 0.04         # V: the spot is not centred
    diff_noise: float = 0.5e-3        # V rms
    sum_noise: float = 1e-3           # V rms
    contact_position: float = 100e-6  # stage position where the substrate touches the free tip
    stage_start: float = 99.5e-6
    stage_velocity: float = 10e-6
    stage_acceleration: float = 1.0
    seed: int = 20100607


def _first_mode():
    """alpha_1 of a clamped-free beam, the mode's share of the thermal energy seen as end
    deflection (12 / alpha^4) and the optical lever's end-slope ratio to the static shape."""
    a = brentq(lambda x: math.cos(x) * math.cosh(x) + 1.0, 1.0, 3.0)
    sig = (math.cosh(a) + math.cos(a)) / (math.sinh(a) + math.sin(a))
    phi = math.cosh(a) - math.cos(a) - sig * (math.sinh(a) - math.sin(a))
    dphi = a * (math.sinh(a) + math.sin(a) - sig * (math.cosh(a) - math.cos(a)))   # L dphi/dx at x = L
    slope_ratio = (dphi / phi) / 1.5                  # static shape: L x'(L) / x(L) = 3/2
    return a, 12.0 / a ** 4, slope_ratio


class NanoWorld:
    def __init__(self, config: NanoWorldConfig | None = None, box=None, clock=_clock.now):
        self.cfg = cfg = config or NanoWorldConfig()
        self.box = box
        self.clock = clock
        self.lock = threading.RLock()
        rng = np.random.default_rng(cfg.seed)
        self.k = cfg.k_nominal * float(rng.uniform(cfg.k_low, cfg.k_high))
        self.sensitivity = cfg.sensitivity_nominal * (
            1.0 + cfg.sensitivity_spread * float(np.clip(rng.standard_normal(), -2, 2)))
        self.rng = np.random.default_rng(cfg.seed + 1)
        liq = liquids.liquid(cfg.liquid)
        self.gamma = liq.surface_tension
        self.molar_volume = WATER_MOLAR_MASS / liq.density
        if cfg.tip_shape == "ellipse":
            if not cfg.tip_semi_axes or len(cfg.tip_semi_axes) != 2 or min(cfg.tip_semi_axes) <= 0:
                raise ValueError(f"an elliptical tip needs two positive semi-axes, got {cfg.tip_semi_axes!r}")
            self.semi_a, self.semi_c = (float(v) for v in cfg.tip_semi_axes)
        elif cfg.tip_shape == "sphere":
            self.semi_a = self.semi_c = float(cfg.tip_radius)
        else:
            raise ValueError(f"tip_shape must be 'sphere' or 'ellipse', got {cfg.tip_shape!r}")
        self.apex_radius = self.semi_a ** 2 / self.semi_c
        self.d0 = cfg.cutoff if cfg.contact_gap is None else float(cfg.contact_gap)
        self.tilt_deg = cfg.tilt_deg + cfg.tilt_error_deg * float(rng.uniform(-1.0, 1.0))
        self.table = self._meniscus_table()
        self.alpha1, self.mode_share, self.slope_ratio = _first_mode()
        self.lever_factor = self.mode_share * self.slope_ratio ** 2   # <x*^2> = factor k_B T / k
        self.stage = Axis(cfg.stage_start, cfg.stage_velocity, cfg.stage_acceleration, 0.0, 200e-6,
                          referenced=True)
        self.t0 = clock()
        self.t = 0.0
        self.state = "free"
        self.volume = 0.0
        self.d = 0.0
        self.pull_offs: list[dict] = []
        self._adhesion_cache: dict = {}
        self.jump_ins: list[dict] = []
        self._thermal_state = {"x": None, "t_last": None, "dt": None}
        self.truth = {"stiffness": self.k, "stiffness_nominal": cfg.k_nominal,
                      "sensitivity": self.sensitivity, "sensitivity_nominal": cfg.sensitivity_nominal,
                      "contact_slope": self.sensitivity * cfg.contact_stiffness / (cfg.contact_stiffness + self.k),
                      "lever_factor": self.lever_factor, "resonance": cfg.resonance, "quality": cfg.quality,
                      "tip_radius": self.apex_radius, "tip_shape": cfg.tip_shape,
                      "tip_semi_axes": [self.semi_a, self.semi_c], "contact_gap": self.d0, "hamaker": cfg.hamaker,
                      "cutoff": cfg.cutoff,
                      "contact_stiffness": cfg.contact_stiffness, "seed": cfg.seed,
                      "tilt_deg": self.tilt_deg,
                      "method": ("Surface Evolver Kelvin meniscus under the tilted tip (simulators/"
                                 f"{cfg.meniscus_table}) + sphere-plane van der Waals (world)" if self.table
                                 else "toroidal Kelvin meniscus at the neck + sphere-plane van der Waals (world)"),
                      "van_der_waals_force": self.van_der_waals(0.0),
                      "force_law": self.force_law(), "pull_offs": self.pull_offs}

    # --- forces ---------------------------------------------------------------------------
    def van_der_waals(self, gap: float) -> float:
        cfg = self.cfg
        return -cfg.hamaker * self.apex_radius / (6.0 * (max(gap, 0.0) + cfg.cutoff) ** 2)

    def _vdw_slope(self, gap: float) -> float:
        cfg = self.cfg
        return cfg.hamaker * self.apex_radius / (3.0 * (max(gap, 0.0) + cfg.cutoff) ** 3)

    def kelvin_radius(self, rh: float, temperature: float) -> float:
        """|r_K| (m) from the Kelvin equation (Lambert 2010, eq. 4.91)."""
        rh = min(max(rh, 1e-6), 1 - 1e-9)
        return self.gamma * self.molar_volume / (R_GAS * temperature * abs(math.log(rh)))

    def _tip(self, t):
        """The tip's meridian at parameter t: radius, height above the apex, surface angle."""
        a, c = self.semi_a, self.semi_c
        return a * math.sin(t), c * (1.0 - math.cos(t)), math.atan2(c * math.sin(t), a * math.cos(t))

    def _toroid(self, gap, phi):
        th1, th2 = math.radians(self.cfg.theta_tip_deg), math.radians(self.cfg.theta_substrate_deg)
        x, z, beta = self._tip(phi)
        h = gap + self.d0 + z
        rho = h / (math.cos(th1 + beta) + math.cos(th2))
        a = x - rho * (1.0 - math.sin(th1 + beta))
        return h, rho, a

    def _neck_force(self, rho, a) -> float:
        return -math.pi * a * self.gamma - math.pi * a * a * self.gamma / rho

    def _volume(self, gap, phi) -> float:
        th2 = math.radians(self.cfg.theta_substrate_deg)
        h, rho, a = self._toroid(gap, phi)
        zc = rho * math.cos(th2)
        x, w = np.polynomial.legendre.leggauss(48)
        z = 0.5 * h * (x + 1.0)
        r = a + rho - np.sqrt(np.maximum(rho * rho - (z - zc) ** 2, 0.0))
        total = 0.5 * h * float(np.sum(w * math.pi * r * r))
        c = h - gap - self.d0                 # the tip's cap inside the meniscus (spheroid cap)
        return total - math.pi * self.semi_a ** 2 * c * c * (3.0 * self.semi_c - c) / (3.0 * self.semi_c ** 2)

    def kelvin_meniscus(self, rh: float, temperature: float, gap: float = 0.0, volume: bool = True) -> dict:
        """The meniscus at ``gap`` whose curvature obeys the Kelvin equation."""
        rk = self.kelvin_radius(rh, temperature)

        def f(phi):
            _, rho, a = self._toroid(gap, phi)
            return (1.0 / rho - 1.0 / a - 1.0 / rk) if a > 0 else 1e12
        lo = 1e-4
        while f(lo) < 0 and lo > 1e-8:
            lo /= 10
        phi = brentq(f, lo, 1.2, xtol=1e-14)
        _, rho, a = self._toroid(gap, phi)
        return {"phi": phi, "r1": rho, "neck": a, "kelvin_radius": rk, "force": self._neck_force(rho, a),
                "volume": self._volume(gap, phi) if volume else None}

    def _meniscus_table(self):
        """The Evolver table's interpolant in (ln |r_K|, tilt) when it was made for this tip,
        contact distance and contact angles (0, the plane's 1 deg standing for 0), else None."""
        cfg = self.cfg
        if not cfg.meniscus_table:
            return None
        import json

        from scipy.interpolate import RectBivariateSpline

        data = json.loads((_HERE / cfg.meniscus_table).read_text())
        same = (cfg.tip_shape == "ellipse" and np.allclose([self.semi_a, self.semi_c], data["tip_semi_axes"], rtol=1e-9)
                and abs(self.d0 - data["separation"]) < 1e-15 and cfg.theta_tip_deg == data["tip_angle_deg"]
                and cfg.theta_substrate_deg <= data["plane_angle_deg"])
        if not same:
            return None
        tilts = np.asarray(data["tilt_deg"])
        if abs(self.tilt_deg) > tilts[-1]:
            raise ValueError(f"tilt_deg: the tip's tilt {self.tilt_deg:.3g} deg lies beyond the meniscus "
                             f"table's {tilts[-1]:g} deg (tools/afm_tilted_meniscus.py)")
        lr = np.log(np.asarray(data["kelvin_radius"]))
        spline = RectBivariateSpline(lr, tilts, np.asarray(data["force_over_gamma"]).T, kx=3, ky=3)
        return {"spline": spline, "log_rk": (float(lr[0]), float(lr[-1]))}

    def contact_capillary_force(self, rh: float, temperature: float) -> float:
        """The capillary force at contact (N, negative): the Evolver table at this |r_K| and
        |tilt| (a tip's force is even in u), or the untilted toroid."""
        men = self.kelvin_meniscus(rh, temperature, volume=False)
        if self.table is None:
            return men["force"]
        lo, hi = self.table["log_rk"]
        x = math.log(men["kelvin_radius"])
        u = abs(self.tilt_deg)
        f = -self.gamma * float(self.table["spline"](min(max(x, lo), hi), u)[0, 0])
        if lo <= x <= hi:
            return f
        # beyond the table: the toroid, scaled to meet the table at its edge
        rh_edge = math.exp(-self.gamma * self.molar_volume / (R_GAS * temperature * math.exp(lo if x < lo else hi)))
        return men["force"] * f / self.kelvin_meniscus(rh_edge, temperature, volume=False)["force"]

    def capillary_force(self, gap: float, volume: float) -> float:
        """Constant-volume meniscus force at ``gap`` (0 beyond the rupture distance)."""
        if gap >= self.rupture_gap(volume):
            return 0.0
        try:
            phi = brentq(lambda p: self._volume(gap, p) - volume, 1e-5, 1.2, xtol=1e-14)
        except ValueError:
            return 0.0
        _, rho, a = self._toroid(gap, phi)
        return self._neck_force(rho, a) if a > 0 else 0.0

    def rupture_gap(self, volume: float) -> float:
        """The gap D at which the bridge breaks: Lian's separation less the contact distance."""
        th = 0.5 * (math.radians(self.cfg.theta_tip_deg) + math.radians(self.cfg.theta_substrate_deg))
        return max((1.0 + 0.5 * th) * volume ** (1.0 / 3.0) - self.d0, 0.0)

    def adhesion(self, rh: float, temperature: float) -> float:
        """The tip-sample force at contact (negative): van der Waals + the Kelvin meniscus
        (memoised on 1e-5 RH and 1 mK: the sampling loop asks at every read)."""
        key = (round(rh, 5), round(temperature, 3))
        hit = self._adhesion_cache.get(key)
        if hit is None:
            if len(self._adhesion_cache) > 20000:
                self._adhesion_cache.clear()
            hit = self._adhesion_cache[key] = (self.van_der_waals(0.0)
                                               + self.contact_capillary_force(rh, temperature))
        return hit

    def force_law(self, temperature: float | None = None) -> dict:
        t = temperature or (self.box.cfg.temperature if self.box is not None else 293.15)
        rh = [0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
        return {"humidity": rh, "pull_off_force": [-self.adhesion(x, t) for x in rh], "temperature": t}

    # --- equilibrium --------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock() - self.t0

    def _box(self, t_world):
        if self.box is None:
            return 0.5, 293.15
        return self.box.humidity(), self.box.temperature()

    def _far_root(self, s: float):
        """The stable free (or bridged) equilibrium gap for separation ``s``, or None."""
        if s <= 0:
            return None
        D = s
        for _ in range(300):
            F = self.van_der_waals(D)
            slope = self._vdw_slope(D)
            if self.state == "bridged" and D < self.rupture_gap(self.volume):
                F += self.capillary_force(D, self.volume)
                slope = max(slope, 10 * self.k)      # a meniscus this short is unstable on a soft lever
            if slope >= self.k:
                return None
            new = s + F / self.k
            if new <= 0:
                return None
            if abs(new - D) < 1e-15:
                return new
            D = new
        return None

    def _update(self, t_world: float) -> float:
        """Advance the tip's state to world time ``t_world``; the static deflection (m)."""
        cfg = self.cfg
        s = cfg.contact_position - self.stage.position(t_world)
        if self.state == "contact":
            rh, temp = self._box(t_world)
            f0 = self.adhesion(rh, temp)
            if s <= -f0 / self.k:
                gap = (s + f0 / self.k) / (1.0 + cfg.contact_stiffness / self.k)
                self.d = gap - s
                return self.d
            men = self.kelvin_meniscus(rh, temp)
            self.volume = men["volume"]
            self.pull_offs.append({"t": t_world, "humidity": rh, "temperature": temp,
                                   "pull_off_force": -f0, "deflection_jump": -f0 / self.k,
                                   "capillary_force": -(f0 - self.van_der_waals(0.0)), "volume": men["volume"],
                                   "kelvin_radius": men["kelvin_radius"], "neck_radius": men["neck"],
                                   "rupture_gap": self.rupture_gap(men["volume"])})
            self.state = "bridged"
        gap = self._far_root(s)
        if gap is None:
            self.state = "contact"
            self.jump_ins.append({"t": t_world, "separation": s})
            return self._update(t_world)
        if self.state == "bridged" and gap >= self.rupture_gap(self.volume):
            self.state = "free"
        self.d = gap - s
        return self.d

    def advance(self) -> None:
        with self.lock:
            self.t = self.now()
            self._update(self.t)

    # --- thermal motion and the optical lever --------------------------------------------------
    def thermal_variance(self, temperature: float) -> float:
        """<x*^2> the optical lever sees from the first mode (m^2)."""
        return self.lever_factor * K_B * temperature / self.k

    def _thermal(self, times: np.ndarray, temperature: float) -> np.ndarray:
        cfg = self.cfg
        var = self.thermal_variance(temperature)
        n = len(times)
        if n == 1:
            return self.rng.normal(0.0, math.sqrt(var), 1)
        dt = float(times[1] - times[0])
        st = self._thermal_state
        w0 = 2 * math.pi * cfg.resonance
        if st["dt"] != dt:
            A = np.array([[0.0, 1.0], [-w0 * w0, -w0 / cfg.quality]])
            Ad = expm(A * dt)
            sig = np.diag([1.0, w0 * w0])
            qd = sig - Ad @ sig @ Ad.T
            st.update(dt=dt, Ad=Ad, L=np.linalg.cholesky(qd + 1e-30 * np.eye(2)))
        fresh = st["x"] is None or st["t_last"] is None or abs(times[0] - st["t_last"] - dt) > 0.5 * dt
        x = (np.array([self.rng.standard_normal(), w0 * self.rng.standard_normal()]) if fresh
             else st["x"])
        noise = self.rng.standard_normal((n, 2)) @ st["L"].T
        a00, a01, a10, a11 = (float(v) for v in st["Ad"].ravel())
        x0, x1 = float(x[0]), float(x[1])
        out = np.empty(n)
        for i in range(n):
            x0, x1 = a00 * x0 + a01 * x1 + noise[i, 0], a10 * x0 + a11 * x1 + noise[i, 1]
            out[i] = x0
        st["x"], st["t_last"] = np.array([x0, x1]), float(times[-1])
        return out * math.sqrt(var)

    def _signals(self, times):
        """(diff, sum) photodiode volts at ``times`` (time.monotonic clock)."""
        cfg = self.cfg
        times = np.asarray(times, dtype=float)
        if len(times) == 1:
            return self._signal_one(float(times[0]))
        with self.lock:
            tw = times - self.t0
            if len(tw) == 1:
                static = np.array([self._update(float(tw[0]))])
            else:
                first, last = self._update(float(tw[0])), self._update(float(tw[-1]))
                static = np.linspace(first, last, len(tw))
            temp = self.box.temperature() if self.box is not None else 293.15
            x = static + self._thermal(tw, temp)
        total = cfg.sum_volts + self.rng.normal(0.0, cfg.sum_noise, len(tw))
        diff = (self.sensitivity * x + cfg.diff_offset) * total / cfg.sum_reference
        return diff + self.rng.normal(0.0, cfg.diff_noise, len(tw)), total

    def _signal_one(self, t: float):
        """``_signals`` at one instant, in floats (a single read, thousands in a force curve):
        the same draws from the same generator and the same arithmetic as the arrays'."""
        cfg = self.cfg
        with self.lock:
            static = self._update(t - self.t0)
            temp = self.box.temperature() if self.box is not None else 293.15
            x = static + self.rng.normal(0.0, math.sqrt(self.thermal_variance(temp)))
        total = cfg.sum_volts + self.rng.normal(0.0, cfg.sum_noise)
        diff = (self.sensitivity * x + cfg.diff_offset) * total / cfg.sum_reference
        return np.array([diff + self.rng.normal(0.0, cfg.diff_noise)]), np.array([total])

    def channels(self) -> dict:
        """Channel functions for a SimulatedVoltageInput: ``diff`` then ``sum`` at the same times."""
        cache = {}

        def diff(t):
            d, s = self._signals(t)
            cache["key"], cache["sum"] = (float(t[0]), len(t)), s
            return d

        def total(t):
            if cache.get("key") == (float(t[0]), len(t)):
                return cache["sum"]
            return self._signals(t)[1]
        return {"diff": diff, "sum": total}
