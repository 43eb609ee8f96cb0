"""Axial dynamics of a liquid bridge between pads: the Kelvin-Voigt model (4.43-4.47).

f = k x + b x' + m x''; k from the exact bridge or the parabolic model (4.44, 4.41),
b = (3 pi / 2) mu r^4 / h^3 (4.45), m = M r^2 / (8 h^2) with M the liquid mass (4.46; the
stray "b" of the extracted formula is a subscript of r_b), gain
G(w) = sqrt((k - w^2 m)^2 + w^2 b^2) (4.47) and the k-, b- and m-regimes.
"""
from __future__ import annotations

import math

import numpy as np

from . import pinned
from .errors import ModelError


def damping_coefficient(radius: float, gap: float, viscosity: float) -> float:
    """b = (3 pi / 2) mu r_b^4 / h^3 (4.45)."""
    if radius <= 0 or gap <= 0 or viscosity <= 0:
        raise ModelError("radius, gap and viscosity must be positive")
    return 1.5 * math.pi * viscosity * radius ** 4 / gap ** 3


def equivalent_mass(radius: float, gap: float, volume: float, density: float) -> float:
    """m = M r_b^2 / (8 h^2), M = rho V (4.46)."""
    if radius <= 0 or gap <= 0 or volume <= 0 or density <= 0:
        raise ModelError("radius, gap, volume and density must be positive")
    return density * volume * radius ** 2 / (8.0 * gap ** 2)


def kelvin_voigt(radius: float, gap: float, volume: float, surface_tension: float,
                 viscosity: float, density: float, stiffness_model: str = "exact") -> dict:
    """k, b, m of the bridge, the resonance sqrt(k/m) / 2 pi where k > 0, and the
    corner frequencies between the regimes (k/b and b/m, in Hz)."""
    if stiffness_model == "exact":
        k = pinned.bridge_stiffness(radius, gap, volume, surface_tension)
    elif stiffness_model == "parabolic":
        k = pinned.parabolic_force(radius, gap, volume, surface_tension)["stiffness"]
    else:
        raise ModelError(f"unknown stiffness model {stiffness_model!r} (exact, parabolic)")
    b = damping_coefficient(radius, gap, viscosity)
    m = equivalent_mass(radius, gap, volume, density)
    # the restoring stiffness of the bridge is -dF/dz with F on the upper pad (negative attractive)
    k_restoring = -k
    f_res = math.sqrt(k_restoring / m) / (2 * math.pi) if k_restoring > 0 else math.nan
    return {"stiffness": k_restoring, "damping": b, "mass": m, "resonance_frequency": f_res,
            "k_b_corner": abs(k_restoring) / b / (2 * math.pi), "b_m_corner": b / m / (2 * math.pi)}


def transfer_function(frequency, stiffness: float, damping: float, mass: float):
    """Complex force/displacement ratio k + i w b - w^2 m at ``frequency`` (Hz)."""
    w = 2 * np.pi * np.asarray(frequency, dtype=float)
    return stiffness - w * w * mass + 1j * w * damping


def gain(frequency, stiffness: float, damping: float, mass: float):
    """G(w) (4.47)."""
    return np.abs(transfer_function(frequency, stiffness, damping, mass))


def regime(frequency: float, stiffness: float, damping: float, mass: float) -> str:
    """Which term dominates the gain at ``frequency``: 'k', 'b' or 'm'."""
    w = 2 * math.pi * frequency
    terms = {"k": abs(stiffness), "b": w * damping, "m": w * w * mass}
    return max(terms, key=terms.get)
