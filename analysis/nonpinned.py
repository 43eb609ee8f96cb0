"""Non-pinned axisymmetric menisci between an upper and a lower solid of revolution
(seed 4.2.3, 4.3.3): imposed contact angles and volume, the wetting position on the upper
solid and the pressure unknown (the double shooting of 4.2.3).

Upper solids (apex or face lowest, at the gap above the lower solid's reference plane
z = 0): Sphere, Cone, TruncatedCone, FlatPunch. Lower solids: Plane, ConicalCavity.

The meridian is integrated in arc length from the triple line on the upper solid down to
the lower solid, direction angle psi with (dr/ds, dz/ds) = (cos psi, sin psi); the Laplace
equation (4.24) reads d psi/ds = -dp/gamma - sin(psi)/r. The starting slope is the seed's
(4.26), dr/dz = 1/tan(phi + theta_1) for a sphere, generalised to any solid whose surface
makes the angle beta with the horizontal at the triple line. The contact angle on the lower
solid and the volume set the two unknowns.

Force on the upper solid (4.27), on the slice through its triple line:
F = pi r1^2 dp - 2 pi r1 gamma sin(theta_1 + beta); negative is attractive. By (4.32) every
slice gives the same total (a test checks it against the plane's triple line).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root

from .errors import ModelError


class Sphere:
    """Sphere of radius R whose lowest point is at the gap; parameter t = filling angle."""

    def __init__(self, radius: float):
        if not (math.isfinite(radius) and radius > 0):
            raise ModelError(f"sphere radius must be positive, got {radius!r}")
        self.radius = radius
        self.t_max = math.pi * 0.95

    @property
    def scale(self) -> float:
        return self.radius

    def point(self, t):
        R = self.radius
        return R * math.sin(t), R * (1.0 - math.cos(t)), t

    def volume_below(self, t) -> float:
        R = self.radius
        hc = R * (1.0 - math.cos(t))
        return math.pi * hc * hc * (3 * R - hc) / 3.0

    def guess_t(self, gap: float, volume: float) -> float:
        R = self.radius
        # small filling angle volume (A.9): V = pi R^2 phi^2 z + pi R^3 phi^4 / 4
        a, b, c = math.pi * R ** 3 / 4, math.pi * R * R * gap, -volume
        phi2 = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
        return min(math.sqrt(phi2), 0.9 * self.t_max)


class Cone:
    """Cone, apex down at the gap, half-angle ``half_angle``; parameter t = generator length."""

    def __init__(self, half_angle: float, length: float = 1e-2):
        if not (0 < half_angle < math.pi / 2):
            raise ModelError("cone half-angle must lie between 0 and 90 deg")
        self.alpha = half_angle
        self.t_max = length
        self._scale = length / 10

    @property
    def scale(self) -> float:
        return self._scale

    def point(self, t):
        return t * math.sin(self.alpha), t * math.cos(self.alpha), math.pi / 2 - self.alpha

    def volume_below(self, t) -> float:
        r, z, _ = self.point(t)
        return math.pi * r * r * z / 3.0

    def guess_t(self, gap: float, volume: float) -> float:
        def excess(t):
            r, z, _ = self.point(t)
            return math.pi * r * r * (z + gap) - self.volume_below(t) - volume
        return brentq(excess, 1e-12 * self.t_max, self.t_max)


class TruncatedCone:
    """Cone of half-angle ``half_angle`` cut by a flat tip of radius ``tip_radius`` (the tip is
    lowest, at the gap); parameter t = distance along the meridian from the axis."""

    def __init__(self, half_angle: float, tip_radius: float, length: float = 1e-2):
        if not (0 < half_angle < math.pi / 2):
            raise ModelError("truncated-cone half-angle must lie between 0 and 90 deg")
        if not tip_radius > 0:
            raise ModelError(f"tip radius must be positive, got {tip_radius!r}")
        self.alpha, self.tip = half_angle, tip_radius
        self.t_max = tip_radius + length
        self._scale = tip_radius

    @property
    def scale(self) -> float:
        return self._scale

    def point(self, t):
        if t <= self.tip:
            return t, 0.0, 0.0
        u = t - self.tip
        return self.tip + u * math.sin(self.alpha), u * math.cos(self.alpha), math.pi / 2 - self.alpha

    def volume_below(self, t) -> float:
        if t <= self.tip:
            return 0.0
        r, h, _ = self.point(t)
        return math.pi * h * (self.tip ** 2 + self.tip * r + r * r) / 3.0

    def wetted(self, t) -> float:
        if t <= self.tip:
            return math.pi * t * t
        u = t - self.tip
        r = self.tip + u * math.sin(self.alpha)
        return math.pi * self.tip ** 2 + math.pi * (self.tip + r) * u

    def guess_t(self, gap: float, volume: float) -> float:
        if gap > 0 and volume / (math.pi * gap) < self.tip ** 2:
            return math.sqrt(volume / (math.pi * gap))
        def excess(t):
            r, z, _ = self.point(t)
            return math.pi * r * r * (z + gap) - self.volume_below(t) - volume
        return brentq(excess, self.tip * (1 + 1e-9), self.t_max)


class FlatPunch:
    """A flat face (an upper plane) at the gap; parameter t = wetted radius."""

    def __init__(self, scale: float = 1e-3):
        self._scale = scale
        self.t_max = 1e3 * scale

    @property
    def scale(self) -> float:
        return self._scale

    def point(self, t):
        return t, 0.0, 0.0

    def volume_below(self, t) -> float:
        return 0.0

    def wetted(self, t) -> float:
        return math.pi * t * t

    def guess_t(self, gap: float, volume: float) -> float:
        if gap <= 0:
            raise ModelError("two planes need a positive gap")
        return math.sqrt(volume / (math.pi * gap))


class Plane:
    """The lower solid: a plane at z = 0."""

    def height(self, r: float) -> float:
        return 0.0

    def slope(self, r: float) -> float:
        return 0.0

    def volume_below(self, r: float, z: float) -> float:
        return 0.0

    def wetted(self, r: float) -> float:
        return math.pi * r * r


class ConicalCavity:
    """The lower solid: a plane at z = 0 pierced by a conical cavity of half-angle
    ``half_angle`` (from the axis) and rim radius ``rim_radius``, apex below."""

    def __init__(self, half_angle: float, rim_radius: float):
        if not (0 < half_angle < math.pi / 2):
            raise ModelError("cavity half-angle must lie between 0 and 90 deg")
        if not rim_radius > 0:
            raise ModelError(f"cavity rim radius must be positive, got {rim_radius!r}")
        self.alpha, self.rim = half_angle, rim_radius
        self.depth = rim_radius / math.tan(half_angle)

    def height(self, r: float) -> float:
        return -self.depth + r / math.tan(self.alpha) if r < self.rim else 0.0

    def slope(self, r: float) -> float:
        return math.pi / 2 - self.alpha if r < self.rim else 0.0

    def volume_below(self, r: float, z: float) -> float:
        """Liquid below the horizontal z inside radius r, down to the cavity wall."""
        if r < self.rim:
            return math.pi * r * r * (z + self.depth) / 3.0
        return math.pi * self.rim ** 2 * self.depth / 3.0

    def wetted(self, r: float) -> float:
        slant = min(r, self.rim) / math.sin(self.alpha)
        area = math.pi * min(r, self.rim) * slant
        return area + (math.pi * (r * r - self.rim ** 2) if r > self.rim else 0.0)


def wetted_area(solid, t) -> float:
    """Area of the upper solid wetted inside the triple line at parameter t."""
    if isinstance(solid, Sphere):
        return 2.0 * math.pi * solid.radius ** 2 * (1.0 - math.cos(t))
    if isinstance(solid, Cone):
        return math.pi * t * t * math.sin(solid.alpha)
    return solid.wetted(t)


def interfacial_energy(solid, sol: "MeniscusSolution", surface_tension: float,
                       theta_solid: float, theta_plane: float, lower=None) -> float:
    """W = gamma (Sigma - cos(theta_1) A_SL1 - cos(theta_2) A_SL2) + constant (4.1, 4.11)."""
    lower = lower or Plane()
    a1 = wetted_area(solid, sol._x[0])
    a2 = lower.wetted(sol.wetting_radius_plane)
    return surface_tension * (sol.surface_area - math.cos(theta_solid) * a1 - math.cos(theta_plane) * a2)


@dataclass
class MeniscusSolution:
    force: float
    laplace_force: float
    tension_force: float
    pressure: float
    wetting_radius_solid: float
    wetting_radius_plane: float
    filling_angle: float
    gap: float
    surface_area: float
    plane_force: float
    r: np.ndarray = field(repr=False)
    z: np.ndarray = field(repr=False)
    ruptured: bool = False


def _check_inputs(gap, volume, surface_tension, theta1, theta2):
    if not math.isfinite(gap) or gap < 0:
        raise ModelError(f"gap must be >= 0, got {gap!r}")
    if not math.isfinite(volume) or volume <= 0:
        raise ModelError(f"volume must be positive, got {volume!r}")
    if not math.isfinite(surface_tension) or surface_tension <= 0:
        raise ModelError(f"surface tension must be positive, got {surface_tension!r}")
    for name, th in (("solid contact angle", theta1), ("plane contact angle", theta2)):
        if not (0.0 <= th < math.pi):
            raise ModelError(f"{name} must lie in [0, 180) deg, got {math.degrees(th):.6g} deg")


def _shoot(solid, lower, gap, theta1, t, P, L):
    """Integrate the meridian (lengths scaled by L) from the upper triple line down to the
    lower solid. Returns (psi_end, volume, r_end, z_end, sol) or None when the meridian never
    reaches it (pinches, climbs away)."""
    r1, zr, beta = solid.point(t)
    r1 /= L
    z1 = (gap + zr) / L
    psi0 = theta1 + beta - math.pi

    def rhs(s, y):
        r, z, psi, _, _ = y
        sp, cp = math.sin(psi), math.cos(psi)
        return (cp, sp, -P - sp / r, -math.pi * r * r * sp, 2.0 * math.pi * r)

    def hit_lower(s, y):
        return y[1] - lower.height(y[0] * L) / L
    hit_lower.terminal = True
    hit_lower.direction = -1

    def pinch(s, y):
        return y[0] - 1e-4 * r1
    pinch.terminal = True

    def climb(s, y):
        return y[1] - (z1 + 2.0 * (r1 + z1))
    climb.terminal = True

    def loop(s, y):
        # a physical meridian between two solids turns by less than a half turn: beyond
        # it the curve loops (nodoid branches crossing the solids)
        return math.pi - abs(y[2] - psi0)
    loop.terminal = True

    span = 20.0 * (r1 + z1) + 10.0
    sol = solve_ivp(rhs, (0.0, span), (r1, z1, psi0, 0.0, 0.0), events=(hit_lower, pinch, climb, loop),
                    rtol=1e-10, atol=1e-12, method="DOP853")
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        return None
    y = sol.y_events[0][0]
    sol.area = y[4]
    return y[2], y[3], y[0], y[1], sol


def _residual(solid, lower, gap, volume, theta1, theta2, L, x):
    t, P = x
    if not (0 < t < solid.t_max):
        return np.array([10.0, 10.0]), None
    out = _shoot(solid, lower, gap, theta1, t, P, L)
    if out is None:
        return np.array([5.0, 5.0]), None
    psi_end, vol, r_end, z_end, _ = out
    liquid = vol * L ** 3 + lower.volume_below(r_end * L, z_end * L) - solid.volume_below(t)
    target = -theta2 + lower.slope(r_end * L)
    d_psi = (psi_end - target + math.pi) % (2 * math.pi) - math.pi
    return np.array([d_psi, (liquid - volume) / volume]), out


def _toroidal_guess(solid, gap, theta1, theta2, t, L):
    r1, zr, beta = solid.point(t)
    height = gap + zr
    denom = math.cos(theta1 + beta) + math.cos(theta2)
    if abs(denom) < 1e-3 or height <= 0:
        return (1.0 / r1) * L
    rho = height / denom
    r_n = r1 - rho * (1.0 - math.sin(theta1 + beta))
    if r_n <= 0:
        r_n = 0.5 * r1
    return (1.0 / r_n - 1.0 / rho) * L


def solve_meniscus(solid, gap: float, volume: float, surface_tension: float,
                   theta_solid: float, theta_plane: float, guess=None, lower=None) -> MeniscusSolution:
    """Meniscus of ``volume`` between ``solid`` at ``gap`` above ``lower`` (default a Plane).
    Raises ModelError when no meniscus of that volume exists (the bridge has ruptured)."""
    _check_inputs(gap, volume, surface_tension, theta_solid, theta_plane)
    lower = lower or Plane()
    L = solid.scale
    if guess is None:
        t0 = solid.guess_t(gap, volume)
        guess = (t0, _toroidal_guess(solid, gap, theta_solid, theta_plane, t0, L))
    fun = lambda x: _residual(solid, lower, gap, volume, theta_solid, theta_plane, L, x)[0]
    sol = root(fun, np.asarray(guess, dtype=float), method="hybr", options={"xtol": 1e-12})
    res, out = _residual(solid, lower, gap, volume, theta_solid, theta_plane, L, sol.x)
    if out is None or np.max(np.abs(res)) > 1e-7:
        raise ModelError(
            f"no meniscus of volume {volume:.4g} m^3 bridges a gap of {gap:.4g} m at these "
            "contact angles (ruptured)")
    t, P = sol.x
    dp = P * surface_tension / L
    psi_end, _, r_end, _, ode = out
    r1, _, beta = solid.point(t)
    laplace = math.pi * r1 * r1 * dp
    tension = -2.0 * math.pi * r1 * surface_tension * math.sin(theta_solid + beta)
    r2 = r_end * L
    plane_force = math.pi * r2 * r2 * dp + 2.0 * math.pi * r2 * surface_tension * math.sin(psi_end)
    result = MeniscusSolution(
        force=laplace + tension, laplace_force=laplace, tension_force=tension, pressure=dp,
        wetting_radius_solid=r1, wetting_radius_plane=r2,
        filling_angle=t if isinstance(solid, Sphere) else math.nan, gap=gap,
        surface_area=ode.area * L * L, plane_force=plane_force, r=ode.y[0] * L, z=ode.y[1] * L)
    result._x = (t, P)
    return result


def force_distance(solid, gaps, volume: float, surface_tension: float, theta_solid: float,
                   theta_plane: float, lower=None) -> list[MeniscusSolution | None]:
    """Menisci along increasing ``gaps`` by continuation (secant predictor); ``None`` once
    ruptured."""
    out: list[MeniscusSolution | None] = []
    guess = None
    history: list[tuple[float, tuple]] = []
    ruptured = False
    for gap in gaps:
        if ruptured:
            out.append(None)
            continue
        if len(history) >= 2:
            (g0, x0), (g1, x1) = history[-2], history[-1]
            if g1 != g0:
                f = (float(gap) - g1) / (g1 - g0)
                guess = tuple(b + f * (b - a) for a, b in zip(x0, x1))
        try:
            sol = solve_meniscus(solid, float(gap), volume, surface_tension, theta_solid,
                                 theta_plane, guess, lower)
        except ModelError:
            try:
                sol = solve_meniscus(solid, float(gap), volume, surface_tension, theta_solid,
                                     theta_plane, None, lower)
            except ModelError:
                ruptured = True
                out.append(None)
                continue
        guess = sol._x
        history.append((float(gap), sol._x))
        out.append(sol)
    return out


def rupture_distance(solid, volume: float, surface_tension: float, theta_solid: float,
                     theta_plane: float, tol: float = 1e-3, lower=None) -> float:
    """Largest gap at which a meniscus of ``volume`` still exists (relative tolerance tol),
    found by continuation then bisection."""
    _check_inputs(0.0, volume, surface_tension, theta_solid, theta_plane)
    scale = volume ** (1.0 / 3.0)
    step = 0.05 * scale
    gap, guess = 0.0, None
    sol = solve_meniscus(solid, 0.0, volume, surface_tension, theta_solid, theta_plane, lower=lower)
    guess = sol._x
    while step > tol * max(gap, scale):
        try:
            trial = solve_meniscus(solid, gap + step, volume, surface_tension, theta_solid,
                                   theta_plane, guess, lower)
            gap += step
            guess = trial._x
        except ModelError:
            step *= 0.5
        if gap > 20 * scale:
            break
    return gap

