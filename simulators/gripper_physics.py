"""The gripper-characterization worlds' own physics (Lambert 2010, sec. 6.2.4): the shapes of a
liquid bridge between a flat gripper face and a substrate (zero gravity), and of a drop hanging
under a flat gripper face (Young-Laplace with gravity), plus the gripper catalogue.

Bridge (contact-angle hysteresis bench): the meridian r(z) climbs from the substrate (z = 0) to
the gripper face (z = gap) with the tangent angle psi from the horizontal,

    dr/dz = cot psi,    dpsi/dz = (P - sin psi / r) / sin psi,    dV/dz = pi r^2,

(P = dp / gamma; psi(0) = pi - theta_substrate, theta_gripper = psi(gap)), Lambert 2010 eq.
4.25 with the hydrostatic term dropped (Bond number ~ 0.03 over a 0.15 mm gap), stepped by a
fixed-step RK4 in z. The volume is conserved; the substrate's contact line moves freely (no
hysteresis); the gripper's line stays pinned while its angle lies between the receding and
advancing angles and moves at the bound otherwise (Lambert 2010, sec. 6.2.4 and page 76 of
[91]; the hysteresis convention of the glossary, sec. 7: "advancing ... when the triple line is
about to move forward").

Pendant drop (gripper-feeding bench): from the apex (bottom) upward with arc length s,

    dx/ds = cos phi,  dz/ds = sin phi,  dphi/ds = 2 b - (rho g / gamma) z - sin phi / x,

(b the apex curvature), the Bashforth-Adams form of the Young-Laplace equation with gravity;
the drop is pinned at the gripper's edge x = d/2; its height h is z there, its contact angle at
the gripper face is phi there (90 deg: the drop's equator at the edge).

ASSUMPTIONS
| item | value | why |
|---|---|---|
| grippers | A..L as in Lambert 2010 sec. 6.2.4: A, B, C, D, I, J coated, E..L not; d nominal 0.5 mm (J 0.3 mm, table 6.3) | the seed's gripper set |
| diameter spread | 2 % per gripper (seeded) | turning tolerance of a 0.5 mm tip (assumed) |
| angles on stainless steel | water 75/50 deg, isopropanol 21/17, L23 22/18, others 30/24 (advancing/receding) | Lambert 2010 table 6.3 (L23); water's large hysteresis (sec. 7.2: "water is not recommended"); water values assumed |
| coating | +3 deg on both angles (an ineffective perfluorosilane layer) | Lambert 2010 sec. 6.2.4: "the currently applied coating ... is not efficient" |
| per-gripper angle spread | 3 deg (advancing), hysteresis 0.8-1.2 x the liquid's (seeded) | figures 6.11-6.12 spreads |
| hanging volume | V = V90(Bo) * f * (1 - exp(-immersion / (0.5 d))) * (1 - 2.2 Bo) * (1 + 0.5 sqrt(Ca_w)) * (1 + 0.01 n) | assumed law: V90 the pinned pendant drop with a 90 deg edge angle (the world's own solution); f = 0.55 + 0.2 (cos theta_r - 0.9) makes h/d ~ 0.3 as in table 6.2; (1 - 2.2 Bo) gravity's drainage of the withdrawn column, sized on table 6.2's A2 (h/d falls 0.026 over Bo 0.012-0.079); Ca_w = mu v / gamma at withdrawal; n a dip-to-dip normal scatter |
| evaporation, edge defects | none | |
"""  # noqa: E501
from __future__ import annotations

import math
import zlib

import numpy as np

G = 9.81
COATED = "ABCDIJ"
GRIPPERS = "ABCDEFGHIJKL"
NOMINAL_DIAMETER = {g: (0.3e-3 if g == "J" else 0.5e-3) for g in GRIPPERS}
ANGLES = {"water": (75.0, 50.0), "isopropanol": (21.0, 17.0), "l23": (22.0, 18.0)}
DEFAULT_ANGLES = (30.0, 24.0)
COATING_SHIFT = 3.0


def _normal(seed: int, *names) -> float:
    key = zlib.crc32("/".join(map(str, names)).encode())
    return float(np.clip(np.random.default_rng([seed, key]).standard_normal(), -2.5, 2.5))


def gripper_properties(seed: int, gripper: str, liquid_name: str, coating: str = "") -> dict:
    """The true diameter and advancing/receding angles of gripper ``gripper`` with a liquid,
    drawn from the bench seed (same seed and gripper: same gripper). ``coating`` "coated" or
    "uncoated" overrides the catalogue's (a re-coated or stripped gripper); "" keeps it."""
    g = gripper.strip().upper()
    if g not in GRIPPERS:
        raise ValueError(f"unknown gripper {gripper!r}; the bench has {', '.join(GRIPPERS)}")
    coated = {"coated": True, "uncoated": False, "": g in COATED}[coating]
    d = NOMINAL_DIAMETER[g] * (1.0 + 0.02 * _normal(seed, "gripper-d", g))
    adv, rec = ANGLES.get(liquid_name.lower(), DEFAULT_ANGLES)
    shift = COATING_SHIFT if coated else 0.0
    theta_a = adv + shift + 3.0 * _normal(seed, "gripper-theta", g, liquid_name.lower(), coated)
    hyst = (adv - rec) * (1.0 + 0.2 * max(-1.0, min(1.0, _normal(seed, "gripper-hyst", g, coated) / 2.5)))
    return {"gripper": g, "coated": coated, "diameter": d, "nominal_diameter": NOMINAL_DIAMETER[g],
            "advancing_angle": theta_a, "receding_angle": theta_a - hyst, "hysteresis": hyst}


# --- zero-gravity bridge --------------------------------------------------------------------

def climb(r_b: float, theta_b: float, P: float, gap: float, steps: int = 100, dense: bool = False):
    """Integrate the bridge meridian from the substrate; returns (r_top, theta_top, volume) or,
    ``dense``, also the arrays z, r. Angles in rad. NaNs if the meridian pinches or turns."""
    dz = gap / steps
    r, psi, v = r_b, math.pi - theta_b, 0.0
    # RK4 in z of (r' = cot psi, psi' = (P - sin psi / r) / sin psi, v' = pi r^2), its four
    # stages written out: the same operations in the same order as a generic step, without
    # its calls and tuples (the bench's solver climbs thousands of times a run)
    sin, cos, pi = math.sin, math.cos, math.pi
    half, sixth, top = 0.5 * dz, dz / 6, math.pi - 0.02
    zs, rs = [0.0], [r]
    for i in range(steps):
        s = sin(psi)
        a1, b1, c1 = cos(psi) / s, (P - s / r) / s, pi * r * r
        r2, p2 = r + half * a1, psi + half * b1
        s = sin(p2)
        a2, b2, c2 = cos(p2) / s, (P - s / r2) / s, pi * r2 * r2
        r3, p3 = r + half * a2, psi + half * b2
        s = sin(p3)
        a3, b3, c3 = cos(p3) / s, (P - s / r3) / s, pi * r3 * r3
        r4, p4 = r + dz * a3, psi + dz * b3
        s = sin(p4)
        a4, b4, c4 = cos(p4) / s, (P - s / r4) / s, pi * r4 * r4
        r += sixth * (a1 + 2 * a2 + 2 * a3 + a4)
        psi += sixth * (b1 + 2 * b2 + 2 * b3 + b4)
        v += sixth * (c1 + 2 * c2 + 2 * c3 + c4)
        if not (r > 0 and 0.02 < psi < top):
            nan = (math.nan, math.nan, math.nan)
            return (*nan, None, None) if dense else nan
        if dense:
            zs.append((i + 1) * dz)
            rs.append(r)
    if dense:
        return r, psi, v, np.array(zs), np.array(rs)
    return r, psi, v


class HysteresisBridge:
    """A bridge of fixed volume between the substrate (free line at ``theta_substrate``) and the
    gripper face (line pinned between ``theta_r`` and ``theta_a``), followed quasi-statically
    through the gap history. Lengths in um internally (the solver's scale), SI outside."""

    def __init__(self, gap: float, volume: float, theta_substrate: float, theta_a: float, theta_r: float,
                 theta_start: float, edge: float = math.inf):
        self.edge = edge * 1e6              # the face's radius: an advancing line stops there (Gibbs)
        self.tb = math.radians(theta_substrate)
        self.ta, self.tr = math.radians(theta_a), math.radians(theta_r)
        self.V = volume * 1e18
        self.gap = gap * 1e6
        guess_r = math.sqrt(self.V / (math.pi * self.gap))
        x = self._solve(("angle", math.radians(theta_start)), (guess_r, 0.0), self.gap)
        if x is None:
            raise ValueError("no initial bridge with these angles and volume")
        self.r_b, self.P = x
        self.r_t, self.theta_t, _ = climb(self.r_b, self.tb, self.P, self.gap)
        self.mode = "pinned"
        self.moved = 0.0                    # how far the gripper's line moved, um (signed)

    def _solve(self, top, x0, gap):
        from scipy.optimize import root

        kind, value = top

        def res(x):
            rt, th, v = climb(x[0], self.tb, x[1] / 100.0, gap)
            if not math.isfinite(v):
                return [1e3, 1e3]
            first = (rt - value) / 10.0 if kind == "radius" else math.degrees(th - value)
            return [first, (v - self.V) / self.V * 100.0]

        sol = root(res, [x0[0], x0[1] * 100.0], method="hybr", options={"xtol": 1e-11})
        if not sol.success or max(abs(v) for v in res(sol.x)) > 1e-5:
            return None
        return float(sol.x[0]), float(sol.x[1]) / 100.0

    def step_to(self, gap: float) -> None:
        """Follow the gap (m) in steps of at most 4 um."""
        target = gap * 1e6
        while abs(target - self.gap) > 1e-9:
            g = self.gap + max(-4.0, min(4.0, target - self.gap))
            self._step(g)

    def _step(self, gap: float) -> None:
        x = self._solve(("radius", self.r_t), (self.r_b, self.P), gap)
        if x is not None:
            rt, th, _ = climb(x[0], self.tb, x[1], gap)
        if x is not None and self.tr <= th <= self.ta:
            self.mode = "pinned"
        else:
            bound = self.ta if (x is None and gap < self.gap) or (x is not None and th > self.ta) else self.tr
            x = self._solve(("angle", bound), (self.r_b, self.P), gap)
            if x is None:
                raise ValueError(f"the bridge has no shape at a {gap:.1f} um gap (ruptured or squeezed out)")
            rt, th, _ = climb(x[0], self.tb, x[1], gap)
            self.mode = "advancing" if bound == self.ta else "receding"
            if rt > self.edge:
                x = self._solve(("radius", self.edge), x, gap)
                if x is None:
                    raise ValueError(f"the bridge spills over the gripper's edge at a {gap:.1f} um gap")
                rt, th, _ = climb(x[0], self.tb, x[1], gap)
                self.mode = "edge"
            self.moved += rt - self.r_t
        self.r_b, self.P = x
        self.r_t, self.theta_t, self.gap = rt, th, gap

    def profile(self, scale: float):
        """(z, r, truth) in px at ``scale`` m/px, as simulators.render.Scene's ``profile``."""
        rt, th, v, z, r = climb(self.r_b, self.tb, self.P, self.gap, steps=400, dense=True)
        k = 1e6 * scale
        truth = {"gap": self.gap / k, "volume": v / k ** 3, "theta_top": math.degrees(th),
                 "theta_bottom": math.degrees(self.tb), "r_top": rt / k, "r_bottom": self.r_b / k,
                 "pressure": self.P * k}
        return z / k, r / k, truth


# --- pendant drop with gravity --------------------------------------------------------------

def pendant(b: float, c: float, a: float, stop: str = "edge", ds: float | None = None, dense: bool = False):
    """Integrate a pendant drop from its apex (curvature b, capillary constant c = rho g / gamma,
    all in one length unit) until x = a (``stop="edge"``, while phi < 90 deg) or phi = 90 deg
    (``"equator"``). Returns dict(x, h, phi, volume[, zs, xs]) or None if the stop is missed."""
    ds = ds or a / 400.0
    s0 = 1e-4 * a
    x, z, phi, v = s0, 0.5 * b * s0 * s0, b * s0, 0.0

    def f(x, z, phi):
        return math.cos(phi), math.sin(phi), 2 * b - c * z - math.sin(phi) / x, math.pi * x * x * math.sin(phi)

    xs, zs = [0.0, x], [0.0, z]
    for _ in range(40000):
        k1 = f(x, z, phi)
        k2 = f(x + 0.5 * ds * k1[0], z + 0.5 * ds * k1[1], phi + 0.5 * ds * k1[2])
        k3 = f(x + 0.5 * ds * k2[0], z + 0.5 * ds * k2[1], phi + 0.5 * ds * k2[2])
        k4 = f(x + ds * k3[0], z + ds * k3[1], phi + ds * k3[2])
        nx = x + ds / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        nz = z + ds / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        nphi = phi + ds / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        nv = v + ds / 6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        hit = (nx >= a and nphi < math.pi / 2) if stop == "edge" else nphi >= math.pi / 2
        if hit:
            w = (a - x) / (nx - x) if stop == "edge" else (math.pi / 2 - phi) / (nphi - phi)
            out = {"x": x + w * (nx - x), "h": z + w * (nz - z), "phi": phi + w * (nphi - phi),
                   "volume": v + w * (nv - v)}
            if dense:
                out["xs"], out["zs"] = np.array(xs + [out["x"]]), np.array(zs + [out["h"]])
            return out
        if stop == "edge" and nphi >= math.pi / 2:
            return None
        x, z, phi, v = nx, nz, nphi, nv
        if dense:
            xs.append(x)
            zs.append(z)
    return None


class PendantFamily:
    """Drops of a liquid (rho, gamma) pinned under a flat face of diameter d: the volume of the
    90-degree drop and the shape of a drop of any smaller volume. Lengths in units of d/2."""

    def __init__(self, diameter: float, density: float, surface_tension: float):
        self.a_si = diameter / 2
        self.c = density * G / surface_tension * self.a_si ** 2        # Bo / 4
        self.bond = density * G * diameter ** 2 / surface_tension
        from scipy.optimize import brentq

        self.b90 = brentq(lambda b: pendant(b, self.c, 1.0, "equator")["x"] - 1.0, 0.3, 3.0, xtol=1e-12)
        self.v90 = pendant(self.b90, self.c, 1.0, "equator")["volume"] * self.a_si ** 3

    def drop(self, volume: float) -> dict:
        """The drop of ``volume`` (m^3, below the 90-degree drop's): h, contact angle, b, and
        its meridian (xs, zs from the apex, m)."""
        from scipy.optimize import brentq

        if not 0 < volume < self.v90:
            raise ValueError(f"hanging volume {volume:.3g} m^3 outside (0, {self.v90:.3g}) for this gripper")
        target = volume / self.a_si ** 3

        def vol(b):
            p = pendant(b, self.c, 1.0, "edge")
            return (p["volume"] if p else math.inf) - target

        # apex curvature b < b90: a sphere of radius 1/b > a reaches the edge before its equator
        b = brentq(vol, 1e-4 * self.b90, self.b90 * (1 - 1e-9), xtol=1e-14, rtol=1e-13)
        p = pendant(b, self.c, 1.0, "edge", dense=True)
        a = self.a_si
        return {"height": p["h"] * a, "contact_angle": math.degrees(p["phi"]), "apex_curvature": b / a,
                "volume": p["volume"] * a ** 3, "xs": p["xs"] * a, "zs": p["zs"] * a}


def hanging_volume(family: PendantFamily, theta_r_deg: float, immersion: float, speed: float,
                   viscosity: float, surface_tension: float, scatter: float) -> float:
    """The world's feeding law (ASSUMPTIONS table): the volume left hanging after a dip."""
    d = 2 * family.a_si
    f = 0.55 + 0.2 * (math.cos(math.radians(theta_r_deg)) - 0.9)
    ca = viscosity * abs(speed) / surface_tension
    wet = 1.0 - math.exp(-max(immersion, 0.0) / (0.5 * d))
    drain = 1.0 - 2.2 * family.bond
    return family.v90 * f * wet * drain * (1.0 + 0.5 * math.sqrt(ca)) * (1.0 + 0.01 * scatter)
