"""Capillary rise (6.14-6.17) with dynamic-angle laws, release ratios (appendix C), Soulie (6.13)."""
import math

import numpy as np
import pytest

from capillab.analysis import capillary_rise as cr
from capillab.analysis import closed_form as cf
from capillab.analysis import release
from capillab.analysis.errors import ModelError
from capillab.analysis.liquids import liquid


@pytest.mark.parametrize("law", cr.LAWS)
def test_dynamic_angle_laws_reduce_to_static_at_rest_and_grow_with_speed(law):
    ts = math.radians(30)
    assert cr.dynamic_angle(ts, 0.0, law) == pytest.approx(ts, abs=1e-9)
    if law != "static":
        angles = [cr.dynamic_angle(ts, ca, law) for ca in (1e-4, 1e-3, 1e-2)]
        assert ts < angles[0] < angles[1] < angles[2] <= math.pi


def test_tanner_law_small_angles():
    # theta_d^3 - theta_s^3 = 72 Ca
    assert cr.dynamic_angle(0.0, 1e-3) == pytest.approx((72e-3) ** (1 / 3))


def test_rise_reaches_jurin_height():
    water = liquid("water")
    out = cr.rise(0.569e-3, water.surface_tension, water.density, water.viscosity, math.radians(20), t_end=2.0)
    assert out["height"][-1] == pytest.approx(out["jurin_height"], rel=0.01)
    assert out["jurin_height"] == pytest.approx(cf.jurin_height(0.569e-3, 0.072, 1000, math.radians(20)))


def test_dynamic_angle_slows_the_rise():
    oil = liquid("L23")
    args = (0.569e-3, oil.surface_tension, oil.density, oil.viscosity, math.radians(10))
    fast = cr.rise(*args, t_end=0.2, law="static")
    slow = cr.rise(*args, t_end=0.2, law="hoffman-voinov-tanner")
    i = len(fast["time"]) // 4
    assert slow["height"][i] < fast["height"][i]
    assert np.all(slow["theta_d"] >= math.radians(10) - 1e-12)


def test_viscous_rise_follows_washburn_at_early_times():
    """Without inertia (very viscous), h^2 = (R gamma cos(theta) / (2 mu)) t while h << h_inf."""
    mu, r, g = 5.0, 0.5e-3, 0.0211
    out = cr.rise(r, g, 973, mu, 0.0, t_end=0.4, h0=1e-5)
    t, h = out["time"][100], out["height"][100]
    assert h ** 2 == pytest.approx(1e-10 + r * g / (2 * mu) * t, rel=0.05)


def test_rise_bad_input():
    with pytest.raises(ModelError, match="does not rise"):
        cr.rise(1e-3, 0.072, 1000, 1e-3, math.radians(100), 1.0)
    with pytest.raises(ModelError, match="unknown dynamic"):
        cr.dynamic_angle(0.3, 0.1, "magic")


def test_release_ratios_match_the_seed():
    assert release.SEED_EXAMPLES["tilt 5 deg"] == pytest.approx(0.436, abs=1e-3)
    assert release.adhesion_ratio(0.10e-3, 0.95e-3) == pytest.approx(0.105, abs=1e-3)
    assert release.dynamic_release_ratio(100.0) == pytest.approx(0.089, abs=1e-3)
    assert release.combined_ratio(0.436, 0.089) == pytest.approx(0.436 * 0.089)
    lo, hi = release.mass_range(0.5e-3, 5e-3)
    assert lo < hi and hi == pytest.approx(5e-3 / 9.81)


def test_soulie_is_attractive_and_decays_with_gap():
    f = cf.soulie_force(1e-3, 1e-3, 0.072, math.radians(20), np.array([0.0, 50e-6, 200e-6]), 1e-11)
    assert np.all(f < 0) and abs(f[0]) > abs(f[1]) > abs(f[2])
    # same order of magnitude as the Derjaguin contact value 2 pi R gamma cos(theta) for R1 = R2
    assert 0.5 < abs(f[0]) / (2 * math.pi * 1e-3 * 0.072 * math.cos(math.radians(20))) < 1.5
