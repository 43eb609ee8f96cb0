"""Lateral statics (4.58-4.65) and the coupled chip/Couette dynamics (4.66-4.83)."""
import math

import numpy as np
import pytest
from scipy.linalg import eigvals

from capillab.analysis import lateral
from capillab.analysis.errors import ModelError

# Table 4.3: (alpha, m~, measured tau_d)
TABLE_4_3 = [(72.6, 770, 18.0), (43.2, 445, 40.6), (57.8, 522, 33.5), (90.8, 661, 22.4),
             (119, 777, 21.9), (395, 597, 6.3), (761, 593, 2.6), (2390, 1030, 0.9), (451, 440, 4.2),
             (669, 552, 3.4), (1580, 855, 2.2), (1700, 386, 2.3), (2190, 439, 1.7), (2610, 484, 2.3),
             (4030, 609, 2.9)]


def fd_damping_time(alpha, mass_ratio, m=200):
    """Independent computation: second-order finite differences in y on [-1, 1] for the
    Couette flow, the same coupled system, slowest eigenvalue (200 intervals: the same slowest
    mode as 400 to 1e-7 over table 4.3, at an eighth of the dense eigensolve's cost)."""
    y = np.linspace(-1, 1, m + 1)
    dy = y[1] - y[0]
    n = m - 1                                  # interior nodes y_1 .. y_{m-1}
    a = np.zeros((n + 2, n + 2))
    for i in range(n):
        a[i, i] = -2 * alpha / dy ** 2
        if i > 0:
            a[i, i - 1] = alpha / dy ** 2
        if i < n - 1:
            a[i, i + 1] = alpha / dy ** 2
    a[n - 1, n + 1] += alpha / dy ** 2       # u(+1) = v (last interior node neighbours the chip)
    a[n, n + 1] = 1.0
    a[n + 1, n] = -1.0
    # u_y(+1) by a one-sided second-order difference: (3 v - 4 u_{m-1} + u_{m-2}) / (2 dy)
    k = alpha / mass_ratio / (2 * dy)
    a[n + 1, n + 1] -= 3 * k
    a[n + 1, n - 1] += 4 * k
    a[n + 1, n - 2] -= k
    lam = eigvals(a)
    return -1.0 / lam.real.max()


def test_lu_bailey_benchmark():
    """alpha = 0.18, m~ = 99: the seed finds tau_d = 0.3958 s / 0.6 ms = 660 (Lu and Bailey 0.3784 s)."""
    assert lateral.damping_time(0.18, 99)["tau_d"] == pytest.approx(0.3958 / 0.6e-3, rel=0.02)


def test_hybrid_assembly_case():
    """Section 6.5.3: alpha = 0.97, m~ = 290 -> tau_d about 900."""
    assert lateral.damping_time(0.97, 290)["tau_d"] == pytest.approx(900, rel=0.02)


@pytest.mark.parametrize("alpha, m, measured", TABLE_4_3)
def test_table_4_3_against_independent_discretisation(alpha, m, measured):
    model = lateral.damping_time(alpha, m)["tau_d"]
    assert model == pytest.approx(fd_damping_time(alpha, m), rel=0.02)


def test_table_4_3_model_follows_the_measurements():
    """The map agrees with the experiments within the scatter the seed shows (figure 4.33):
    within a factor 2.5 of the measured tau_d for every row, and the ranks mostly agree."""
    model = np.array([lateral.damping_time(a, m)["tau_d"] for a, m, _ in TABLE_4_3])
    measured = np.array([t for *_, t in TABLE_4_3])
    assert np.all(np.abs(np.log(model / measured)) < math.log(2.5))
    assert np.corrcoef(np.log(model), np.log(measured))[0, 1] > 0.8


def test_chebyshev_resolution_converged():
    assert lateral.damping_time(761, 593, n=16)["tau_d"] == pytest.approx(
        lateral.damping_time(761, 593, n=40)["tau_d"], rel=1e-6)


def test_regimes_change_across_the_border():
    """Small alpha: oscillating chip (underdamped); large alpha / small m~: overdamped."""
    assert lateral.damping_time(0.18, 99)["regime"] == "underdamped"
    assert lateral.damping_time(4030, 609)["regime"] == "overdamped"
    # along a line of growing alpha the slowest mode stops oscillating once
    regimes = [lateral.damping_time(a, 609)["regime"] for a in np.logspace(2, 4, 30)]
    switches = sum(r1 != r2 for r1, r2 in zip(regimes, regimes[1:]))
    assert regimes[0] == "underdamped" and regimes[-1] == "overdamped" and switches == 1


def test_fitted_law_close_to_the_map_in_its_domain():
    for a, m in ((72.6, 770), (2390, 1030), (4030, 609), (451, 440)):
        assert lateral.fitted_damping_time(a, m) == pytest.approx(lateral.damping_time(a, m)["tau_d"], rel=0.3)
    with pytest.raises(ModelError):
        lateral.fitted_damping_time(5, 500)


def test_map_shape():
    grid = lateral.damping_map(np.logspace(np.log10(40), np.log10(4000), 16), np.logspace(np.log10(400), 3, 14))
    assert grid.shape == (16, 14) and np.all(grid > 0)


def test_circular_lateral_force_small_shift_and_integral():
    r, h, g = 50e-6, 70e-6, 0.325          # Lambert 2010's Surface Evolver benchmark (figure 4.29)
    k = lateral.circular_lateral_stiffness(r, h, g)
    assert k == pytest.approx(math.pi * r * g / h)
    small = lateral.circular_lateral_force(r, h, g, 1e-9)
    assert small == pytest.approx(-k * 1e-9, rel=1e-6)
    s = 40e-6
    theta = np.linspace(0, 2 * math.pi, 200001)
    integrand = np.cos(theta) ** 2 / np.sqrt(1 + np.cos(theta) ** 2 * s * s / h / h)
    direct = -g * r * s / h * np.trapezoid(integrand, theta)
    assert lateral.circular_lateral_force(r, h, g, s) == pytest.approx(direct, rel=1e-8)
    assert abs(lateral.circular_lateral_force(r, h, g, s)) < k * s   # softens with the shift


def test_square_pads():
    c, h, g = 380e-6, 50e-6, 0.425
    assert lateral.square_lateral_stiffness(c, h, g) == pytest.approx(2 * c * g / h)
    assert lateral.square_lateral_force(c, h, g, 1e-9) == pytest.approx(-2 * c * g / h * 1e-9, rel=1e-6)
    assert lateral.square_lateral_force(c, h, g, 1.0) == pytest.approx(-2 * g * c, rel=1e-6)


def test_dimensionless_numbers():
    d = lateral.dimensionless_numbers(mass=14.8e-3, stiffness=1.0, viscosity=0.971, density=971,
                                      area=math.pi * 4.7e-3 ** 2, gap=0.3e-3)
    assert d["tau"] == pytest.approx(math.sqrt(14.8e-3))
    assert d["alpha"] == pytest.approx(4 * 1e-3 * d["tau"] / 0.3e-3 ** 2)
    with pytest.raises(ModelError):
        lateral.dimensionless_numbers(-1, 1, 1, 1, 1, 1)
