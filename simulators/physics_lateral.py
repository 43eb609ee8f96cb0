"""The lateral world's own restoring force of a meniscus between two circular pads shifted by s
(Lambert 2010 sec. 4.3.5, fig. 4.28): the minimal surface, not the sheared cylinder.

The force comes from a table of Surface Evolver minimal surfaces (K. Brakke, Surface Evolver
manual 2.70), computed once by ``tools/lateral_minimal_surface.py`` and shipped beside this
module (``lateral_minimal_surface.json``, its parameters recorded in it): a pinned bridge of
volume pi R^2 h between equal pads, f = F / (gamma R) and kappa = k h / (gamma R) over h/R
0.1-1.0 and s/h 0-1.2, each with its Richardson uncertainty. At run time each gap row is a
cubic Hermite interpolant in s/h (values f, slopes -kappa, extended as an odd function), and
the rows are joined by a cubic spline in log(h/R). Past the table's last shift the force
follows the ruled (sheared) surface's, gamma times the derivative of its lateral area by
Gauss-Legendre quadrature, scaled to meet the table at its edge: a far field the protocols do
not reach (their shifts stay below the gap).

The analysis uses the closed forms (Lambert 2010 eqs. 4.58 and 4.61) and never this table, so
a measured-against-model difference is physics: eq. 4.58 is the sheared cylinder, which "does
not have a constant curvature" (Lambert 2010, p. on fig. 4.29); the minimal surface's force is
below it, by 0.6 % at s = h for h/R = 0.1 and by 13 % at s = 1.2 h for h/R = 1. At small
shifts the two agree (the cylinder's m = 1 Jacobi field is linear along the axis, so
k = pi R gamma / h is exact there).
"""
from __future__ import annotations

import functools
import json
from importlib import resources

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

TABLE = "lateral_minimal_surface.json"
METHOD = ("minimal surfaces tabulated by Surface Evolver (simulators/lateral_minimal_surface.json, "
          "tools/lateral_minimal_surface.py), Hermite-interpolated in s/h and splined in log(h/R)")


@functools.lru_cache(maxsize=1)
def load_table() -> dict:
    """The shipped minimal-surface table (package data of capillab.simulators)."""
    return json.loads(resources.files(__package__).joinpath(TABLE).read_text())


def lateral_area(pad_radius: float, gap: float, shift: np.ndarray, nodes: int = 64) -> np.ndarray:
    """Area of the ruled surface P(phi, t) = (R cos phi + t s, R sin phi, t h), 0 <= t <= 1."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    phi = np.pi * (x + 1.0)                               # [0, 2 pi]
    wt = np.pi * w
    s = np.atleast_1d(np.asarray(shift, dtype=float))[:, None]
    # |dP/dphi x dP/dt| = R sqrt(h^2 + s^2 cos^2 phi)
    integrand = pad_radius * np.sqrt(gap * gap + (s * np.cos(phi)) ** 2)
    return integrand @ wt


def ruled_force(pad_radius: float, gap: float, surface_tension: float, shift, nodes: int = 64):
    """-gamma dA/ds of the ruled surface, the derivative taken under the quadrature."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    c2 = np.cos(np.pi * (x + 1.0)) ** 2
    s = np.atleast_1d(np.asarray(shift, dtype=float))[:, None]
    return -surface_tension * pad_radius * (s * c2 / np.sqrt(gap * gap + s * s * c2)) @ (np.pi * w)


def _rows(table: dict, x: np.ndarray, key: str = "force") -> np.ndarray:
    """Each gap row's Hermite interpolant (odd in s/h) at shift ratios ``x`` (|x| <= table's)."""
    xs = np.asarray(table["shift_ratio"], float)
    f = np.asarray(table[key], float)
    slope = -np.asarray(table["stiffness"], float)          # df/dx = -kappa
    nodes = np.r_[-xs[:0:-1], xs]
    out = []
    for fr, kr in zip(f, slope):
        spline = CubicHermiteSpline(nodes, np.r_[-fr[:0:-1], fr], np.r_[kr[:0:-1], kr])
        out.append(spline(x))
    return np.array(out)


def _check_gap_ratio(table: dict, gap_ratio: float) -> None:
    lo, hi = table["gap_ratio"][0], table["gap_ratio"][-1]
    if not lo <= gap_ratio <= hi:
        raise ValueError(f"the lateral world's minimal-surface table covers h/R {lo:g}-{hi:g}, "
                         f"not {gap_ratio:.3g} (regenerate it with tools/lateral_minimal_surface.py)")


def minimal_surface_force(pad_radius: float, gap: float, surface_tension: float, shift) -> np.ndarray:
    """Force on the shifted pad along +s (N) of the minimal surface, at shifts ``shift`` (m)."""
    table = load_table()
    hr = gap / pad_radius
    _check_gap_ratio(table, hr)
    s = np.atleast_1d(np.asarray(shift, dtype=float))
    x_max = float(table["shift_ratio"][-1])
    x = np.clip(s / gap, -x_max, x_max)
    rows = _rows(table, np.r_[x, x_max])
    f = CubicSpline(np.log(table["gap_ratio"]), rows, axis=0)(np.log(hr))
    force = surface_tension * pad_radius * f[:-1]
    far = np.abs(s) > x_max * gap
    if np.any(far):
        edge = surface_tension * pad_radius * f[-1] / ruled_force(pad_radius, gap, surface_tension,
                                                                    [x_max * gap])[0]
        force[far] = edge * ruled_force(pad_radius, gap, surface_tension, s[far])
    return force


def small_shift_stiffness(pad_radius: float, gap: float, surface_tension: float) -> tuple[float, float]:
    """(k, its Evolver uncertainty) at s = 0, N/m: the table's kappa splined in log(h/R)."""
    table = load_table()
    hr = gap / pad_radius
    _check_gap_ratio(table, hr)
    lg = np.log(table["gap_ratio"])
    kappa = np.asarray(table["stiffness"], float)[:, 0]
    u = np.asarray(table["stiffness_u"], float)[:, 0]
    scale = surface_tension * pad_radius / gap
    return float(CubicSpline(lg, kappa)(np.log(hr))) * scale, float(np.interp(np.log(hr), lg, u)) * scale


def force_table(pad_radius: float, gap: float, surface_tension: float, s_max: float,
                points: int = 4001) -> tuple[np.ndarray, np.ndarray, float]:
    """(shifts, force on the shifted pad along +s, small-shift stiffness) of the world's physics."""
    s = np.linspace(-s_max, s_max, points)
    force = minimal_surface_force(pad_radius, gap, surface_tension, s)
    k, _ = small_shift_stiffness(pad_radius, gap, surface_tension)
    return s, force, k
