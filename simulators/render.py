"""Synthetic back-lit side views with exact Young-Laplace profiles and known truth.

Scene units are pixels. The liquid bridge between two flat solids (faces horizontal before
the tilt) comes from the non-pinned meniscus solver between a flat punch and a plane
(analysis.nonpinned) with the requested contact angles, gap and volume; gravity is
neglected (small Bond number, as for Lambert 2010's sub-millimetre menisci). Rendering uses
the signed distance to each boundary for exact anti-aliasing, then Gaussian blur, uneven
lighting and noise. The bright lens core a back-lit liquid shows is drawn in the middle of
the liquid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Scene:
    width: int = 1024
    height: int = 768
    gap: float = 300.0              # px between the faces
    radius: float = 180.0           # px, contact radius on the bottom face
    theta_top: float = 60.0         # deg, through the liquid from the solid face
    theta_bottom: float = 60.0
    tilt: float = 0.0               # deg, whole scene
    blur: float = 1.5               # px
    noise: float = 0.01             # fraction of the contrast
    background: float = 200.0
    dark: float = 20.0
    lighting: float = 0.15          # peak-to-peak uneven lighting, fraction
    center: tuple[float, float] | None = None   # (u, v) of the gap centre
    seed: int = 0
    pad_half_width: float | None = None          # finite pads (px) instead of full-width solids
    profile: tuple | None = None                 # (z, r, truth) to draw instead of solving


def _climb(r_b: float, theta_b: float, P: float, h: float, t_eval=None):
    """Integrate the meridian upwards from the bottom contact (r_b, 0), leaving the face at
    theta_b through the liquid, with d psi/ds = P - sin(psi)/r (P = dp/gamma), until z = h.
    Returns the solve_ivp result, or None if the curve pinches, loops or turns back."""
    from scipy.integrate import solve_ivp

    psi0 = math.pi - theta_b

    def rhs(s, y):
        r, z, psi, v = y
        return (math.cos(psi), math.sin(psi), P - math.sin(psi) / r, math.pi * r * r * math.sin(psi))

    def top(s, y):
        return y[1] - h
    top.terminal, top.direction = True, 1

    def pinch(s, y):
        return y[0] - 1e-3 * r_b
    pinch.terminal = True

    def back(s, y):
        return y[1] + 1e-6 * h
    back.terminal = True

    def loop(s, y):
        return math.pi - abs(y[2] - psi0)
    loop.terminal = True

    sol = solve_ivp(rhs, (0.0, 50 * (h + r_b)), (r_b, 0.0, psi0, 0.0), events=(top, pinch, back, loop),
                    rtol=1e-11, atol=1e-12, method="RK45", t_eval=t_eval)
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        return None
    return sol


def _top_state(r_b: float, theta_b: float, P: float, h: float):
    """The meridian's state (r, z, psi) where it reaches z = h, or None where :func:`_climb`
    gives None: the same equation and end events, stepped by Hairer's DOP853 in Fortran
    (scipy.integrate.ode; solve_ivp steps from Python at several times the cost, and the
    pressure search shoots a few hundred times per bridge). The top is located within the
    last step by Newton on the arc length (dz/ds = sin psi)."""
    from scipy.integrate import ode

    psi0 = math.pi - theta_b
    sin, cos = math.sin, math.cos

    def rhs(s, y):
        psi = y[2]
        sin_psi = sin(psi)
        return (cos(psi), sin_psi, P - sin_psi / y[0])

    steps = [(0.0, (r_b, 0.0, psi0))]        # the last two accepted steps are all Newton needs
    end = {"kind": None}
    r_pinch, z_back = 1e-3 * r_b, -1e-6 * h

    def solout(s, y):
        if s == steps[-1][0]:
            return 0
        r, z, psi = y.tolist()
        steps[:] = steps[-1], (s, (r, z, psi))
        if z - h >= 0:
            end["kind"] = "top"
        elif r < r_pinch or z < z_back or math.pi - abs(psi - psi0) < 0:
            end["kind"] = "other"
        return -1 if end["kind"] else 0

    o = ode(rhs).set_integrator("dop853", rtol=1e-11, atol=1e-12, nsteps=100000)
    o.set_solout(solout)
    o.set_initial_value(steps[0][1], 0.0)
    with np.errstate(all="ignore"):
        o.integrate(50 * (h + r_b))
    if end["kind"] != "top":
        return None
    (sa, ya), (sb, yb) = steps[-2], steps[-1]
    step = ode(rhs).set_integrator("dop853", rtol=1e-11, atol=1e-12, nsteps=100000)
    s_new, y_new = sa + (sb - sa) * (h - ya[1]) / (yb[1] - ya[1]), yb
    for _ in range(12):
        step.set_initial_value(ya, sa)
        y_new = tuple(step.integrate(s_new))
        dz = sin(y_new[2])
        if dz <= 0 or abs(y_new[1] - h) < 1e-12 * h:
            break
        s_new = min(max(s_new - (y_new[1] - h) / dz, sa), sb)
    return y_new


_PROFILES: dict = {}


def bridge_profile(scene: Scene):
    """Exact zero-gravity Young-Laplace bridge between two parallel faces: bottom contact
    radius ``scene.radius``, angles ``theta_bottom`` and ``theta_top`` (the pressure found by
    bisection). Returns (z, r) from the bottom face to the top face and the truth.

    The bridge depends on those four numbers alone, not on the view (frame size, tilt, blur,
    lighting, noise, seed), and its pressure search shoots a few hundred meridians: a bridge
    rendered again, in another view or with other noise, is taken from the last ones solved.
    Its arrays are read-only (shared between the callers) and its truth is a fresh dict."""
    key = (float(scene.radius), float(scene.gap), float(scene.theta_bottom), float(scene.theta_top))
    entry = _PROFILES.get(key)          # one lookup: another camera's thread may clear the dict
    if entry is None:
        z, r, truth = _solve_bridge(scene.radius, scene.gap, scene.theta_bottom, scene.theta_top)
        z.flags.writeable = r.flags.writeable = False
        entry = (z, r, truth)
        if len(_PROFILES) >= 32:
            _PROFILES.clear()
        _PROFILES[key] = entry
    z, r, truth = entry
    return z, r, dict(truth)


def _solve_bridge(r_b, h, theta_bottom, theta_top):
    """:func:`bridge_profile`'s solve: the pressures that meet both angles, the least extreme
    shape among them, and its meridian densely sampled."""
    from scipy.optimize import brentq

    tb, tt = math.radians(theta_bottom), math.radians(theta_top)

    def top_angle(P):
        y = _top_state(r_b, tb, P, h)
        return math.nan if y is None else y[2] - tt

    grid = np.linspace(-6.0, 6.0, 241) / min(r_b, h)
    vals = np.array([top_angle(P) for P in grid])
    ok = np.nonzero(np.isfinite(vals[:-1]) & np.isfinite(vals[1:]) & (np.sign(vals[:-1]) != np.sign(vals[1:])))[0]
    roots = []
    for i in ok:
        P = brentq(top_angle, grid[i], grid[i + 1], xtol=1e-14)
        sol = _climb(r_b, tb, P, h)
        if sol is not None:
            r_all = sol.y[0]
            roots.append((max(r_all.max(), sol.y_events[0][0][0]) / r_all.min(), P, sol))
    if not roots:
        raise ValueError(f"no bridge with angles {theta_bottom}/{theta_top} deg, bottom radius "
                         f"{r_b} px and gap {h} px")
    # the least extreme of the shapes that meet both angles
    _, P, end = min(roots, key=lambda root: root[:2])
    s_end = end.t_events[0][0]
    ye = end.y_events[0][0]
    dense = _climb(r_b, tb, P, h, t_eval=np.linspace(0.0, s_end, 4000))
    z, r = dense.y[1], dense.y[0]
    truth = {"gap": h, "volume": float(ye[3]), "theta_top": math.degrees(ye[2]),
             "theta_bottom": theta_bottom, "r_top": float(ye[0]), "r_bottom": r_b, "pressure": P}
    order = np.argsort(z)
    return z[order], r[order], truth


def _lighting(scene: Scene, u, v):
    a = scene.lighting
    return 1.0 + a * (0.5 * (u / scene.width - 0.5) + 0.5 * (v / scene.height - 0.5)) \
        - a * 0.3 * ((u / scene.width - 0.5) ** 2 + (v / scene.height - 0.5) ** 2)


_GEOMETRY: dict = {}


def _geometry(W: int, H: int, uc: float, vc: float, tilt: float, lighting: float):
    """Scene coordinates of every pixel (X along the faces, Z up from the centre line) and the
    uneven lighting, which depend only on the view: kept for the next frame of the same view."""
    key = (W, H, uc, vc, tilt, lighting)
    if key not in _GEOMETRY:
        u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
        phi = math.radians(tilt)
        du, dv = u - uc, v - vc
        X = du * math.cos(phi) + dv * math.sin(phi)
        Zc = -(-du * math.sin(phi) + dv * math.cos(phi))
        light = _lighting(Scene(width=W, height=H, lighting=lighting), u, v)
        if len(_GEOMETRY) > 8:
            _GEOMETRY.clear()
        _GEOMETRY[key] = (X, Zc, light)
    return _GEOMETRY[key]


def render(scene: Scene, wet: bool = True, rng=None):
    """The image (float32) and the truth; ``wet=False`` gives the dry reference."""
    import cv2

    rng = rng if rng is not None else np.random.default_rng(scene.seed)
    W, H = scene.width, scene.height
    uc, vc = scene.center or (W / 2, H / 2)
    X, Zc, light = _geometry(W, H, uc, vc, scene.tilt, scene.lighting)
    h = scene.gap
    Z = Zc + h / 2
    c_solid = np.clip(0.5 + np.maximum(Z - h, -Z), 0.0, 1.0)
    if scene.pad_half_width is not None:
        c_solid = c_solid * np.clip(0.5 + scene.pad_half_width - np.abs(X), 0.0, 1.0)
    transmission = 1.0 - c_solid * (1.0 - 0.04)
    truth = {"gap": h, "tilt": scene.tilt}
    if wet:
        z, r, truth = scene.profile if scene.profile is not None else bridge_profile(scene)
        truth = dict(truth)
        truth["tilt"] = scene.tilt
        dr = np.gradient(r, z)
        # the liquid lies between the faces: only the rows that cross them are computed
        rows = np.flatnonzero((Z.max(axis=1) > -0.5) & (Z.min(axis=1) < h + 0.5))
        if rows.size:
            band = slice(rows[0], rows[-1] + 1)
            Xb, Zb = X[band], Z[band]
            Zq = np.clip(Zb, z[0], z[-1])
            rz = np.interp(Zq, z, r)
            cosn = 1.0 / np.sqrt(1.0 + np.interp(Zq, z, dr) ** 2)
            d = (np.abs(Xb) - rz) * cosn
            c_liq = np.clip(0.5 - d, 0.0, 1.0) * ((Zb > -0.5) & (Zb < h + 0.5))
            core = np.exp(-(Xb / (0.25 * np.maximum(rz, 1.0))) ** 2) * 0.55
            t_liq = 0.1 + core
            transmission[band] = transmission[band] * (1.0 - c_liq * (1.0 - t_liq))
        truth["axis"] = (uc, vc)
    img = scene.background * light * (scene.dark / scene.background
                                      + (1 - scene.dark / scene.background) * transmission)
    img = img.astype(np.float32)
    if scene.blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), scene.blur)
    if scene.noise > 0:
        img = img + rng.normal(0.0, scene.noise * (scene.background - scene.dark), img.shape).astype(np.float32)
    return img, truth


def render_gauge(width=1024, height=768, thickness=500.0, tilt=0.5, blur=1.5, noise=0.01, seed=1):
    """A slip gauge (an opaque block of ``thickness`` px) across a back-lit field."""
    import cv2

    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    phi = math.radians(tilt)
    n = -(u - width / 2) * math.sin(phi) + (v - height / 2) * math.cos(phi)
    c = np.clip(0.5 + (thickness / 2 - np.abs(n)), 0.0, 1.0)
    img = (200.0 * (1.0 - 0.9 * c)).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), blur)
    img += rng.normal(0.0, noise * 180.0, img.shape).astype(np.float32)
    return img, {"thickness": thickness, "tilt": tilt}


def render_sessile(width=1024, height=768, base_radius=220.0, theta=70.0, tilt=0.0, blur=1.5, noise=0.01,
                   baseline=560.0, wet=True, seed=2, rng=None, reflection: float = 0.0):
    """A sessile drop (zero-gravity spherical cap: exact Young-Laplace) of base radius and
    contact angle on a substrate whose face is at row ``baseline``: opaque, or, with
    ``reflection`` > 0, a mirror that shows the back light (at that fraction) and the drop's
    mirror image below the baseline."""
    import cv2

    rng = rng if rng is not None else np.random.default_rng(seed)
    th = math.radians(theta)
    R = base_radius / math.sin(th)
    z0 = -R * math.cos(th)
    h = R * (1 - math.cos(th))
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    phi = math.radians(tilt)
    du, dv = u - width / 2, v - baseline
    X = du * math.cos(phi) + dv * math.sin(phi)
    Z = -(-du * math.sin(phi) + dv * math.cos(phi))
    c_solid = np.clip(0.5 - Z, 0.0, 1.0)
    transmission = 1.0 - c_solid * (0.96 if reflection <= 0 else 1.0 - reflection)
    if reflection > 0:
        Z = np.abs(Z)                 # the mirror image below the baseline
    if wet:
        d = np.hypot(X, Z - z0) - R
        c_liq = np.clip(0.5 - d, 0.0, 1.0) * (Z > -0.5)
        core = 0.55 * np.exp(-(X / (0.25 * base_radius)) ** 2)
        transmission = transmission * (1.0 - c_liq * (1.0 - (0.1 + core)))
    img = (200.0 * (1.0 + 0.1 * (u / width - 0.5)) * (0.1 + 0.9 * transmission)).astype(np.float32)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    img += rng.normal(0.0, noise * 180.0, img.shape).astype(np.float32)
    volume = math.pi * h * h * (3 * R - h) / 3.0
    return img, {"theta": theta, "base_width": 2 * base_radius, "height": h, "volume": volume, "tilt": tilt}


def render_pendant(width: int, height: int, half_width: float, face_row: float, xs=None, zs=None,
                   axis: float | None = None, blur: float = 1.5, noise: float = 0.01, rng=None,
                   lighting: float = 0.1, supersample: int = 5):
    """A flat-ended cylindrical gripper (opaque, from the image's top edge down to ``face_row``,
    ``half_width`` px either side of ``axis``) with, when ``xs``/``zs`` are given, a drop hanging
    under its face: the meridian x(z) in px, z up from the apex (zs increasing to the drop's
    height, xs[-1] the contact radius). Coverage by ``supersample``-fold supersampling, then the
    back-lit drop's lens core, Gaussian blur, uneven lighting and noise."""
    import cv2

    rng = rng if rng is not None else np.random.default_rng(0)
    axis = (width - 1) / 2 + 0.31 if axis is None else axis
    n = supersample
    off = (np.arange(n) + 0.5) / n - 0.5
    u = (np.arange(width)[:, None] + off[None, :]).ravel()
    v = (np.arange(height)[:, None] + off[None, :]).ravel()
    X = np.abs(u - axis)[None, :]
    V = v[:, None]
    solid = (X < half_width) & (V < face_row)
    liquid = np.zeros_like(solid)
    truth = {"face_row": face_row, "axis": axis, "half_width": half_width, "drop": False}
    if xs is not None:
        h = float(zs[-1])
        Z = h - (V - face_row)                          # height above the apex
        inside = (Z > 0) & (Z < h)
        rz = np.interp(np.clip(Z, 0.0, h), zs, xs)
        liquid = inside & (X < rz) & ~solid
        truth.update(drop=True, height_px=h, apex_row=face_row + h, contact_radius_px=float(xs[-1]))
    c_solid = solid.reshape(height, n, width, n).mean(axis=(1, 3))
    c_liq = liquid.reshape(height, n, width, n).mean(axis=(1, 3))
    uu = np.arange(width, dtype=np.float64)[None, :]
    vv = np.arange(height, dtype=np.float64)[:, None]
    core = 0.55 * np.exp(-((uu - axis) / (0.25 * half_width)) ** 2)
    trans = (1.0 - c_solid * 0.96) * (1.0 - c_liq * (1.0 - (0.1 + core)))
    light = 1.0 + lighting * (0.5 * (uu / width - 0.5) + 0.5 * (vv / height - 0.5))
    img = (200.0 * light * (0.1 + 0.9 * trans)).astype(np.float32)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        img += rng.normal(0.0, noise * 180.0, img.shape).astype(np.float32)
    return img, truth
