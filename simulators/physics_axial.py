"""The simulated worlds' own axisymmetric liquid-bridge physics, written independently of
``analysis/`` (docs/design.md section 3: every end-to-end comparison checks two methods).

Formulation. The meridian is a graph r(z) integrated upwards in the height z (the analysis
integrates in arc length from the upper triple line down, with a double shooting). The
axisymmetric Laplace equation (Lambert 2010, eqs. 4.24-4.25) in that variable reads

    r'' = (1 + r'^2) / r - (dp / gamma) (1 + r'^2)^(3/2),

with dp the pressure jump (inside minus outside). Lengths are scaled by the sphere radius R
(or the pad radius), pressures by gamma / R, forces by gamma R.

Sphere over plane (non-pinned, imposed contact angles). The integration starts on the
plane with the contact angle there (r' = -cot theta_plane) at a trial wetted radius r2, and
runs up until it meets a sphere with the right contact angle: at height z the tangent makes
the angle psi with the horizontal, the sphere contact with angle theta_sphere then sits at
the filling angle beta = psi - theta_sphere (Lambert 2010, eq. 4.26), so the profile meets
the sphere where r(z) = R sin(beta); that fixes the gap D = z - R (1 - cos beta) as an
*output*. One trajectory (r2, dp) gives (D, V, F) with no shooting at all. At fixed volume
the family is followed in dp (one 1-D root on r2 per dp); the stable branch runs from solid
contact (D = 0) to the fold where D(dp) is largest: beyond it no bridge of that volume
exists, which is the world's rupture gap. The force on the upper solid is evaluated on the
plane's triple line (Lambert 2010, eq. 4.27 at the lower slice, eq. 4.32 makes every slice
equal): F = pi r2^2 dp - 2 pi r2 gamma sin(theta_plane), negative attractive. At rupture the
liquid splits at the neck of the last profile: what lies below the neck stays on the plane
(ASSUMPTION A1; Lambert 2010 appendix C defines only the force ratio phi = F_min / F_max).

Pinned bridge between two equal coaxial pads (harmonic bench), symmetric about its mid-plane:
the integration starts at the neck or belly (r' = 0) and the unknowns (r_neck, dp) meet the
pad radius and the volume (scipy root); the axial stiffness is the world's own finite
difference of that force in the gap.

ASSUMPTIONS
| id | what | value | why |
|----|------|-------|-----|
| A1 | liquid split at rupture | at the neck of the fold profile | no split law in the seed |
| A2 | free drop shape before the bridge forms | spherical cap (gravity neglected) | Bond number (R / capillary length)^2 < 0.04 for the benches |
"""  # noqa: E501
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root

METHOD_SPHERE_PLANE = ("world's own sphere/plane meniscus: r(z) integrated upwards from the plane's "
                       "triple line (Laplace eq. in the height z), upper contact found as an event, "
                       "fixed-volume family traced by pseudo-arclength continuation in (r2, dp); "
                       "rupture at the fold of D")
METHOD_PINNED = ("r(z) integrated from the mid-plane (Laplace eq. in the height z), neck radius and "
                 "pressure solved for pad radius and volume; stiffness by central differences")


def _rhs(z, y, P):
    r, p = y[0], y[1]
    q = 1.0 + p * p
    return [p, q / r - P * q ** 1.5, math.pi * r * r]


# --------------------------------------------------------------------------- sphere / plane
@dataclass
class Trajectory:
    gap: float          # D / R
    volume: float       # V / R^3
    force: float        # F / (gamma R)
    beta: float         # filling angle on the sphere
    split: float        # fraction of the volume below the neck (stays on the plane)


def shoot(r2: float, P: float, th_sphere: float, th_plane: float, zmax: float = 4.0,
          dense: bool = False):
    """One meridian from the plane (dimensionless, R = gamma = 1); None if it never meets the
    sphere with the right angle."""
    def meet(z, y, P):
        beta = math.atan2(1.0, y[1]) - th_sphere
        return y[0] - (math.sin(beta) if beta < math.pi / 2 else 1.0)
    meet.terminal, meet.direction = True, 1

    def thin(z, y, P):
        return y[0] - 1e-5
    thin.terminal = True

    def flat(z, y, P):                       # beta = 0: the sphere cannot be met any more
        return math.atan2(1.0, y[1]) - th_sphere
    flat.terminal, flat.direction = True, -1

    s = solve_ivp(_rhs, (0.0, zmax), [r2, -1.0 / math.tan(th_plane), 0.0], args=(P,),
                  events=(meet, thin, flat), rtol=1e-8, atol=1e-11, dense_output=dense)
    if not len(s.t_events[0]):
        return None
    z, y = float(s.t_events[0][0]), s.y_events[0][0]
    beta = math.atan2(1.0, y[1]) - th_sphere
    hc = 1.0 - math.cos(beta)
    volume = float(y[2]) - math.pi * hc * hc * (3.0 - hc) / 3.0
    force = math.pi * r2 * r2 * P - 2.0 * math.pi * r2 * math.sin(th_plane)
    split = math.nan
    if dense:
        # the neck: r' = 0 between the plane and the contact (concave menisci)
        zz = np.linspace(0.0, z, 400)
        yy = s.sol(zz)
        i = int(np.argmin(yy[0]))
        split = float(yy[2][i]) / volume if volume > 0 else math.nan
    return Trajectory(z - hc, volume, force, beta, split)


def _eval(x, th1, th2):
    t = shoot(x[0], x[1], th1, th2)
    return None if t is None else np.array([t.gap, t.volume, t.force])


def _jacobian(x, th1, th2, base):
    """d(D, V, F)/d(r2, P) by forward differences."""
    J = np.empty((3, 2))
    for j, h in enumerate((1e-7 * max(x[0], 1e-3), 1e-7 * max(abs(x[1]), 1.0))):
        y = np.array(x, dtype=float)
        y[j] += h
        e = _eval(y, th1, th2)
        if e is None:
            y[j] -= 2 * h
            e = _eval(y, th1, th2)
            h = -h
        J[:, j] = (e - base) / h
    return J


def _contact(volume, th1, th2):
    """(r2, P) of the bridge at solid contact, D = 0 (2-D Newton from a small-volume guess:
    the gap under a sphere is r^2 / 2R, the volume there pi r^4 / 4R)."""
    r2 = (4.0 * volume) ** 0.25
    x = np.array([min(r2, 0.95), -(math.cos(th1) + math.cos(th2)) / (0.5 * min(r2, 0.95) ** 2)])
    for _ in range(60):
        e = _eval(x, th1, th2)
        if e is None:
            x = np.array([x[0] * 0.9, x[1] * 0.8])
            continue
        res = np.array([e[0], e[1] - volume])
        if abs(res[0]) < 1e-11 and abs(res[1]) < 1e-11 * max(volume, 1e-3):
            return x
        J = _jacobian(x, th1, th2, e)[:2]
        dx = np.linalg.solve(J, -res)
        lim = 0.2 * np.array([x[0], max(abs(x[1]), 1.0)])
        x = x + np.clip(dx, -lim, lim)
    raise ArithmeticError(f"sphere/plane: no bridge of volume {volume:g} R^3 at contact")


@lru_cache(maxsize=64)
def sphere_plane_curve(volume: float, th_sphere: float, th_plane: float, points: int = 40):
    """Dimensionless F(D) at fixed V / R^3 from contact to rupture: (gaps, forces, rupture_gap,
    split at rupture). Angles in rad. The family V(r2, dp) = V is traced by pseudo-arclength
    continuation in the (r2, dp) plane from solid contact to the fold of D."""
    th1, th2 = th_sphere, th_plane
    x0 = _contact(volume, th1, th2)
    scale = np.array([x0[0], max(abs(x0[1]), 1.0)])      # continue in O(1) variables
    e = _eval(x0, th1, th2)
    rows = [(0.0, e)]
    u = x0 / scale
    us = [u]
    s_len, ds = 0.0, 0.03
    tol = 1e-9 * volume
    for _ in range(400):
        J = _jacobian(u * scale, th1, th2, e) * scale   # d(D, V, F)/du
        gV = J[1]
        t = np.array([-gV[1], gV[0]]) / np.hypot(*gV)
        ref = J[0] if len(us) < 2 else (us[-1] - us[-2])
        t = t if t @ ref > 0 else -t
        v = u + ds * t
        ok = False
        for _ in range(8):
            ev = _eval(v * scale, th1, th2)
            if ev is None:
                break
            err = ev[1] - volume
            if abs(err) < tol:
                ok = True
                break
            v = v - err * gV / (gV @ gV)
        if not ok or ev[0] < rows[-1][1][0]:   # no bridge there, or past the fold of D
            if ds < 2e-4:
                break
            ds /= 4
            continue
        s_len += float(np.hypot(*(v - u)))
        u, e = v, ev
        us.append(u)
        rows.append((s_len, e))
        ds = min(ds * 1.5, 0.15)
    x = u * scale
    D = np.array([r[1][0] for r in rows])
    F = np.array([r[1][2] for r in rows])
    D[0] = 0.0
    rupture = float(D[-1])
    fold = shoot(x[0], x[1], th1, th2, dense=True)
    keep = np.concatenate([[True], np.diff(D) > 0])
    D, F = D[keep], F[keep]
    gaps = np.linspace(0.0, rupture, points)
    forces = np.interp(gaps, D, F)
    return tuple(gaps), tuple(forces), rupture, float(fold.split)


def _cache_dir():
    import os
    from pathlib import Path

    base = os.environ.get("CAPILLAB_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "capillab")
    return Path(base) / "worlds"


def cached_sphere_plane_curve(volume: float, th_sphere: float, th_plane: float):
    """``sphere_plane_curve`` kept on disk (JSON, keyed by the dimensionless sample), so a bench
    builds its tables once per machine."""
    import json
    import os

    key = f"sp-v{volume:.6e}-a{th_sphere:.6f}-b{th_plane:.6f}.json"
    path = _cache_dir() / key
    try:
        data = json.loads(path.read_text())
        return tuple(data["gaps"]), tuple(data["forces"]), data["rupture"], data["split"]
    except (OSError, ValueError, KeyError):
        pass
    gaps, forces, rupture, split = sphere_plane_curve(volume, th_sphere, th_plane)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"gaps": gaps, "forces": forces, "rupture": rupture, "split": split,
                                   "method": METHOD_SPHERE_PLANE}))
        tmp.replace(path)
    except OSError:
        pass
    return gaps, forces, rupture, split


def spherical_drop_height(radius: float, volume: float, theta: float) -> float:
    """How far a drop of ``volume`` hanging on the bottom of a sphere sticks out below it
    (spherical cap meeting the sphere at the contact angle; ASSUMPTION A2)."""
    if volume <= 0:
        return 0.0

    def parts(beta):
        a = radius * math.sin(beta)
        ang = beta + theta                          # the free surface's angle with the horizontal
        rho = a / math.sin(ang)
        H = rho * (1.0 - math.cos(ang))             # liquid cap height below the contact circle
        hs = radius * (1.0 - math.cos(beta))        # solid cap height below it
        v = math.pi * H * H * (3 * rho - H) / 3 - math.pi * hs * hs * (3 * radius - hs) / 3
        return v, H - hs

    top = min(math.pi - theta - 1e-6, math.pi / 2)
    beta = brentq(lambda b: parts(b)[0] - volume, 1e-6, top)
    return parts(beta)[1]


def sessile_drop_height(volume: float, theta: float) -> float:
    """Height of a spherical-cap drop of ``volume`` on a plane at contact angle theta."""
    if volume <= 0:
        return 0.0
    shape = (2.0 - 3.0 * math.cos(theta) + math.cos(theta) ** 3) / 3.0
    rho = (volume / (math.pi * shape)) ** (1.0 / 3.0)
    return rho * (1.0 - math.cos(theta))


def sessile_drop_radius(volume: float, theta: float) -> float:
    if volume <= 0:
        return 0.0
    shape = (2.0 - 3.0 * math.cos(theta) + math.cos(theta) ** 3) / 3.0
    return (volume / (math.pi * shape)) ** (1.0 / 3.0) * math.sin(theta)


# --------------------------------------------------------------------------- pinned pads
def _half_profile(r_neck: float, P: float, half: float, dense: bool = False):
    """From the mid-plane (r = r_neck, r' = 0) up by ``half``: (r at the pad, volume of the half)."""
    s = solve_ivp(_rhs, (0.0, half), [r_neck, 0.0, 0.0], args=(P,), rtol=1e-10, atol=1e-13,
                  dense_output=dense)
    if s.status != 0:
        return None
    return s


def pinned_bridge(pad_radius: float, gap: float, volume: float, surface_tension: float,
                  guess: tuple[float, float] | None = None) -> dict:
    """The symmetric pinned bridge between pads of radius ``pad_radius`` (SI): neck radius,
    pressure, force on the upper pad (negative attractive), the profile and the apparent
    contact angle with the pads (deg)."""
    R, g = pad_radius, surface_tension
    h, v = gap / R, volume / R ** 3
    x0 = guess or (1.0 if abs(v - math.pi * h) < 0.3 * math.pi * h else (v / (math.pi * h)) ** 0.5, 1.0)

    def res(x):
        s = _half_profile(x[0], x[1], h / 2)
        if s is None:
            return [1.0, 1.0]
        return [s.y[0, -1] - 1.0, 2 * s.y[2, -1] / v - 1.0]

    sol = root(res, x0, method="hybr", options={"xtol": 1e-12})
    if not sol.success or max(abs(e) for e in res(sol.x)) > 1e-8:
        raise ArithmeticError(f"pinned bridge: no solution for gap {gap:g} m, volume {volume:g} m^3")
    rn, P = float(sol.x[0]), float(sol.x[1])
    s = _half_profile(rn, P, h / 2, dense=True)
    slope = float(s.y[1, -1])                     # dr/dz at the upper pad
    force = math.pi * rn * rn * P - 2.0 * math.pi * rn           # on the neck slice (r' = 0)
    zz = np.linspace(0.0, h / 2, 1000)
    rr = s.sol(zz)[0]
    z = np.concatenate([h / 2 - zz[::-1], h / 2 + zz[1:]]) * R
    r = np.concatenate([rr[::-1], rr[1:]]) * R
    angle = math.degrees(math.atan2(1.0, slope))    # in the liquid, between the pad and the free surface
    return {"neck": rn * R, "pressure": P * g / R, "force": force * g * R, "z": z, "r": r,
            "contact_angle": angle, "x": (rn, P)}


def pinned_stiffness(pad_radius: float, gap: float, volume: float, surface_tension: float,
                     rel_step: float = 2e-3) -> tuple[float, float, float]:
    """(k, F(h), fitted cubic coefficients) of the pinned bridge: k = -dF_upper/dh... returned
    as the restoring stiffness of the force on the *bottom* pad, d(-F_upper)/dh, by central
    differences (fourth order) of the world's own solutions."""
    base = pinned_bridge(pad_radius, gap, volume, surface_tension)
    d = rel_step * gap
    f = {}
    for k in (-2, -1, 1, 2):
        f[k] = pinned_bridge(pad_radius, gap + k * d, volume, surface_tension, guess=base["x"])["force"]
    dF = (f[-2] - 8 * f[-1] + 8 * f[1] - f[2]) / (12 * d)
    return -dF, base["force"], base


# --------------------------------------------------------------------------- squeeze film
def squeeze_film(pad_radius: float, gap: float, viscosity: float, density: float,
                 nodes: int = 400) -> tuple[float, float]:
    """Damping b and added mass m of the liquid squeezed between two discs, computed on a radial
    finite-difference grid: the lubrication (Reynolds) equation
    (1/rho) d/drho(rho h^3/(12 mu) dp/drho) = dh/dt with p(R) = 0, and the kinetic energy of the
    radial plug flow u = -rho h'/(2 h). Returns (b, m) with F_bottom = b h' + m h'' convention
    (Lambert 2010 eqs. 4.45-4.46 are the closed forms these discretisations approach)."""
    R, h, mu = pad_radius, gap, viscosity
    rho = (np.arange(nodes) + 0.5) * (R / nodes)           # cell centres
    dr = R / nodes
    faces = np.arange(1, nodes + 1) * dr                  # outer faces of each cell
    # finite volumes: flux through the outer face of cell i, -faces h^3/(12 mu) dp/drho, equals
    # the volume the wall displaces inside it per unit h' (rate 1): integral rho drho
    cond = faces * h ** 3 / (12 * mu)
    A = np.zeros((nodes, nodes))
    rhs = -(rho * dr)                                    # unit squeezing rate, per radian
    for i in range(nodes):
        if i < nodes - 1:
            A[i, i] -= cond[i] / dr
            A[i, i + 1] += cond[i] / dr
        else:                                            # p = 0 at R (half a cell away)
            A[i, i] -= cond[i] / (0.5 * dr)
        if i > 0:
            A[i, i] -= cond[i - 1] / dr
            A[i, i - 1] += cond[i - 1] / dr
    p = np.linalg.solve(A, rhs)                          # pressure per unit closing rate
    b = float(np.sum(p * 2 * math.pi * rho * dr))        # force on a pad per unit closing rate
    u = rho / (2 * h)                                    # plug flow speed per unit h'
    energy = 0.5 * density * np.sum(u * u * 2 * math.pi * rho * dr * h)
    m = 2.0 * float(energy)                              # T = m h'^2 / 2
    return abs(b), m
