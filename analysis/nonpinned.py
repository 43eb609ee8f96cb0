"""Non-pinned axisymmetric menisci between an upper solid of revolution and a plane
(seed 4.2.3, 4.3.3): imposed contact angles and volume, wetting position and pressure
unknown (the double shooting of 4.2.3).

The meridian is integrated in arc length from the triple line on the upper solid down to
the plane, direction angle psi (dr/ds, dz/ds) = (cos psi, sin psi); the Laplace equation
(4.24) reads d psi/ds = -dp/gamma - sin(psi)/r. The starting slope is the seed's (4.26),
dr/dz = 1/tan(phi + theta_1) for a sphere, generalised to any solid whose surface makes
the angle beta with the horizontal at the triple line. The two unknowns (the wetting
position on the solid and dp) are set by the contact angle on the plane and the volume.

Force on the upper solid (4.27) is evaluated on the plane's triple line:
F = pi r^2 dp - 2 pi r gamma sin(theta_2); negative is attractive.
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


def wetted_area(solid, t) -> float:
    """Area of the solid wetted inside the triple line at parameter t."""
    if isinstance(solid, Sphere):
        return 2.0 * math.pi * solid.radius ** 2 * (1.0 - math.cos(t))
    if isinstance(solid, Cone):
        return math.pi * t * t * math.sin(solid.alpha)
    raise TypeError(type(solid).__name__)


def interfacial_energy(solid, sol: "MeniscusSolution", surface_tension: float,
                       theta_solid: float, theta_plane: float) -> float:
    """W = gamma (Sigma - cos(theta_1) A_SL1 - cos(theta_2) A_SL2) + constant (4.1, 4.11)."""
    a1 = wetted_area(solid, sol._x[0])
    a2 = math.pi * sol.wetting_radius_plane ** 2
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


def _shoot(solid, gap, theta1, t, P, L, dense=False):
    """Integrate the meridian (lengths scaled by L) from the solid's triple line to z = 0.
    Returns (psi_end, volume, r_end, sol) or None when the meridian never reaches the plane."""
    r1, zr, beta = solid.point(t)
    r1 /= L
    z1 = (gap + zr) / L
    psi0 = theta1 + beta - math.pi

    def rhs(s, y):
        r, z, psi, _, _ = y
        sp, cp = math.sin(psi), math.cos(psi)
        return (cp, sp, -P - sp / r, -math.pi * r * r * sp, 2.0 * math.pi * r)

    def hit_plane(s, y):
        return y[1]
    hit_plane.terminal = True
    hit_plane.direction = -1

    def pinch(s, y):
        return y[0] - 1e-4 * r1
    pinch.terminal = True

    def climb(s, y):
        return y[1] - (z1 + 2.0 * (r1 + z1))
    climb.terminal = True

    span = 20.0 * (r1 + z1) + 10.0
    sol = solve_ivp(rhs, (0.0, span), (r1, z1, psi0, 0.0, 0.0), events=(hit_plane, pinch, climb),
                    rtol=1e-10, atol=1e-12, dense_output=dense, method="DOP853")
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        return None
    y = sol.y_events[0][0]
    sol.area = y[4]
    return y[2], y[3], y[0], sol


def _residual(solid, gap, volume, theta1, theta2, L, x):
    t, P = x
    if not (0 < t < solid.t_max):
        return np.array([10.0, 10.0]), None
    out = _shoot(solid, gap, theta1, t, P, L)
    if out is None:
        return np.array([5.0, 5.0]), None
    psi_end, vol, r_end, _ = out
    liquid = vol * L ** 3 - solid.volume_below(t)
    d_psi = (psi_end + theta2 + math.pi) % (2 * math.pi) - math.pi
    return np.array([d_psi, (liquid - volume) / volume]), out


def _toroidal_guess(solid, gap, theta1, theta2, t, L):
    r1, zr, beta = solid.point(t)
    height = gap + zr
    denom = math.cos(theta1 + beta) + math.cos(theta2)
    if abs(denom) < 1e-3:
        return (1.0 / r1) * L
    rho = height / denom
    r_n = r1 - rho * (1.0 - math.sin(theta1 + beta))
    if r_n <= 0:
        r_n = 0.5 * r1
    return (1.0 / r_n - 1.0 / rho) * L


def solve_meniscus(solid, gap: float, volume: float, surface_tension: float,
                   theta_solid: float, theta_plane: float, guess=None) -> MeniscusSolution:
    """Meniscus of ``volume`` between ``solid`` (Sphere, Cone) at ``gap`` above a plane.
    Raises ModelError when no meniscus of that volume exists (the bridge has ruptured)."""
    _check_inputs(gap, volume, surface_tension, theta_solid, theta_plane)
    L = solid.scale
    if guess is None:
        t0 = solid.guess_t(gap, volume)
        guess = (t0, _toroidal_guess(solid, gap, theta_solid, theta_plane, t0, L))
    fun = lambda x: _residual(solid, gap, volume, theta_solid, theta_plane, L, x)[0]
    sol = root(fun, np.asarray(guess, dtype=float), method="hybr", options={"xtol": 1e-12})
    res, out = _residual(solid, gap, volume, theta_solid, theta_plane, L, sol.x)
    if out is None or np.max(np.abs(res)) > 1e-7:
        raise ModelError(
            f"no meniscus of volume {volume:.4g} m^3 bridges a gap of {gap:.4g} m at these "
            "contact angles (ruptured)")
    t, P = sol.x
    dp = P * surface_tension / L
    _, _, r_end, ode = out
    r2 = r_end * L
    laplace = math.pi * r2 * r2 * dp
    tension = -2.0 * math.pi * r2 * surface_tension * math.sin(theta_plane)
    r1 = solid.point(t)[0]
    profile = ode.y
    result = MeniscusSolution(
        force=laplace + tension, laplace_force=laplace, tension_force=tension, pressure=dp,
        wetting_radius_solid=r1, wetting_radius_plane=r2, filling_angle=t if isinstance(solid, Sphere)
        else math.nan, gap=gap, surface_area=ode.area * L * L, r=profile[0] * L, z=profile[1] * L)
    result._x = (t, P)
    return result


def force_distance(solid, gaps, volume: float, surface_tension: float, theta_solid: float,
                   theta_plane: float) -> list[MeniscusSolution | None]:
    """Menisci along increasing ``gaps`` by continuation; ``None`` once ruptured."""
    out: list[MeniscusSolution | None] = []
    guess = None
    history: list[tuple[float, tuple]] = []
    ruptured = False
    for gap in gaps:
        if ruptured:
            out.append(None)
            continue
        if len(history) >= 2:   # secant predictor along the curve
            (g0, x0), (g1, x1) = history[-2], history[-1]
            if g1 != g0:
                f = (float(gap) - g1) / (g1 - g0)
                guess = tuple(b + f * (b - a) for a, b in zip(x0, x1))
        try:
            sol = solve_meniscus(solid, float(gap), volume, surface_tension, theta_solid,
                                 theta_plane, guess)
        except ModelError:
            try:
                sol = solve_meniscus(solid, float(gap), volume, surface_tension, theta_solid,
                                     theta_plane, None)
            except ModelError:
                ruptured = True
                out.append(None)
                continue
        guess = sol._x
        history.append((float(gap), sol._x))
        out.append(sol)
    return out


def rupture_distance(solid, volume: float, surface_tension: float, theta_solid: float,
                     theta_plane: float, tol: float = 1e-3) -> float:
    """Largest gap at which a meniscus of ``volume`` still exists (relative tolerance tol),
    found by continuation then bisection."""
    _check_inputs(0.0, volume, surface_tension, theta_solid, theta_plane)
    scale = volume ** (1.0 / 3.0)
    step = 0.05 * scale
    gap, guess = 0.0, None
    sol = solve_meniscus(solid, 0.0, volume, surface_tension, theta_solid, theta_plane)
    guess = sol._x
    while step > tol * max(gap, scale):
        try:
            trial = solve_meniscus(solid, gap + step, volume, surface_tension, theta_solid,
                                   theta_plane, guess)
            gap += step
            guess = trial._x
        except ModelError:
            step *= 0.5
        if gap > 20 * scale:
            break
    return gap
