"""The capillary-rise world's column against the closed-form limits of the 1D Newton law (Lambert
2010, eq. 6.17) for every catalogued liquid and tube radii 0.1-1 mm: finite everywhere (the
fixed-step RK4 is unstable for a viscous oil in a fine tube, 8 nu dt / R^2 > 2.8), within
0.5 % of Jurin's height (eq. 6.14) at long times, and at short times within 5 % of
Lucas-Washburn, h^2 = gamma R cos(theta) t / (2 mu) (viscous column), or, where inertia
still rules while the column is short, of the inertial rise h = sqrt(2 gamma cos(theta) /
(rho R)) t (Quere 1997, Europhys. Lett. 39, 533). A static angle: both limits assume one."""
from __future__ import annotations

import math

import pytest

from capillab.analysis import liquids
from capillab.simulators.rise_world import AngleLaw, G, RiseODE

RADII = (0.1e-3, 0.2e-3, 0.5e-3, 1.0e-3)
THETA = math.radians(20.0)
H0 = 1e-6                      # the world's starting column


def _short_time_law(liq, R, c, h_jurin):
    """(name, t, closed-form height) of the short-time law that holds for this tube, or None: a
    time when the column is well above its starting height (50 h0) and below 10 % of Jurin's
    (gravity negligible), 30 inertial times 1/c after contact (Lucas-Washburn) or before 1/20
    of one (inertial)."""
    lw = liq.surface_tension * R * math.cos(THETA) / (2 * liq.viscosity)      # h^2 = lw t
    t = max(30.0 / c, (50 * H0) ** 2 / lw)
    if math.sqrt(lw * t) <= 0.1 * h_jurin:
        return "Lucas-Washburn", t, math.sqrt(lw * t)
    v = math.sqrt(2 * liq.surface_tension * math.cos(THETA) / (liq.density * R))   # h = v t
    t = 50 * H0 / v
    if t <= 0.05 / c and v * t <= 0.1 * h_jurin:
        return "inertial", t, v * t
    return None


@pytest.mark.parametrize("name", [liq.name for liq in liquids._TABLE])
def test_rise_world_is_finite_and_meets_its_limits(name):
    liq = liquids.liquid(name)
    for R in RADII:
        ode = RiseODE(R, liq, AngleLaw("static", THETA))
        h_jurin = 2 * liq.surface_tension * math.cos(THETA) / (liq.density * G * R)
        c = ode.c
        short = _short_time_law(liq, R, c, h_jurin)
        if short is not None:
            law, t, want = short
            h, theta = ode.at(t)
            assert math.isfinite(h) and math.isfinite(theta), (name, R, t)
            assert h == pytest.approx(want, rel=0.05), (name, R, law, t)
        # the viscous approach to rest takes c h_J / g; an inertial column rings down as exp(-c t / 2)
        t_long = max(10 * c * h_jurin / G, 15.0 / c)
        h, theta = ode.at(t_long)
        assert math.isfinite(h) and math.isfinite(theta), (name, R, t_long)
        assert h == pytest.approx(h_jurin, rel=5e-3), (name, R, t_long)


def test_a_short_time_law_covers_most_tubes():
    """Where neither short-time law holds (inertia and viscosity comparable while the column
    is short) only the long-time limit is checked: a few tubes, not most."""
    none = []
    for liq in liquids._TABLE:
        for R in RADII:
            c = 8 * liq.viscosity / (liq.density * R * R)
            if _short_time_law(liq, R, c, 2 * liq.surface_tension * math.cos(THETA) / (liq.density * G * R)) is None:
                none.append((liq.name, R))
    assert len(none) <= len(liquids._TABLE) * len(RADII) // 3, none
