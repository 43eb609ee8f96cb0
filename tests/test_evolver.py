"""Surface Evolver in the loop (issue 30): the seed's Evolver benchmarks on coarse meshes.

Each test names the agreement it measured (Evolver 2.70, 8 segments around the contact line,
three levels: about a second a run). Tolerances are the Richardson uncertainty of the run
(``u``) times a small factor, plus a floor where the seed's own comparison is the point.
The heavier reproduction (finer meshes, the fig. 4.29 sweep) is ``benchmarks/evolver.py``.
"""
import math
import os
import shutil

import pytest

from capillab.analysis import evolver as ev
from capillab.analysis import lateral, pinned
from capillab.analysis.errors import ModelError, SolverFailed

HAVE_EVOLVER = any(shutil.which(n) for n in ev._CANDIDATES)
if not HAVE_EVOLVER and os.environ.get("CAPILLAB_REQUIRE_EVOLVER"):
    raise RuntimeError("CAPILLAB_REQUIRE_EVOLVER is set but Surface Evolver is not installed "
                       "(apt-get install evolver-nox)")
needs_evolver = pytest.mark.skipif(
    not HAVE_EVOLVER, reason="Surface Evolver is not installed (apt-get install evolver-nox; "
                             ".ci/run installs it)")
COARSE = ev.Schedule(segments=8, levels=3)


def _circle_bridge(R, h, V, gamma, **kw):
    pad = ev.Pad("circle", R)
    return ev.Bridge(pad, pad, h, V, gamma, **kw)


# --- no program needed ---------------------------------------------------------------------

def test_richardson_estimate_recovers_a_second_order_limit():
    q = [1.0 + 0.3 / 4 ** k for k in range(3)]          # error ~ h^2, h halves per level
    e = ev.Estimate.from_levels(q)
    assert e.value == pytest.approx(1.0, abs=1e-12)
    assert e.order == pytest.approx(2.0)
    assert e.uncertainty == pytest.approx(0.3 / 16)       # the correction to the finest level


def test_datafile_names_boundaries_constraints_and_volume():
    b = ev.Bridge(ev.Pad("square", 500e-6), ev.Plane(math.radians(60)), 100e-6, 2.5e-11, 0.325,
                  shift=10e-6, tilt=math.radians(3))
    text, script, L = ev.datafile(b, ev.Schedule(segments=16), fd=("shift",))
    assert L == pytest.approx(250e-6)
    assert "boundary 1 parameters 1" in text and "constraint 10" in text
    assert "volume" in text.split("bodies")[1]
    assert "fd_shift" in script and script.rstrip().endswith("quit;")


def test_missing_program_names_the_debian_package(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.delenv("CAPILLAB_EVOLVER", raising=False)
    with pytest.raises(ev.EvolverMissing, match="evolver-nox"):
        ev.find_evolver()


def test_bad_geometry_is_an_input_error():
    with pytest.raises(ModelError):
        ev.Pad("hexagon", 1e-4)
    with pytest.raises(ModelError):
        _circle_bridge(1e-4, -1e-4, 1e-12, 0.072)
    with pytest.raises(ModelError):
        ev.datafile(ev.Bridge(ev.Pad("square", 1e-4), ev.Pad("square", 1e-4), 1e-4, 1e-12, 0.07),
                    ev.Schedule(segments=10))


# --- axial benchmarks (sec. 4.3.3 validations, fig. 4.19) -----------------------------------

@needs_evolver
def test_cylinder_force_is_minus_pi_r_gamma_and_energy_methods_agree():
    """Pinned cylinder, V = pi R^2 h (sec. 4.3.3 benchmark F = -pi R gamma, dp = gamma/R).
    Measured (R = 1, h = 1.4, gamma = 1): F = -3.1411 +- 0.012 (pressure + tension) and
    -3.139 by -dE/dh, against -3.1416; dp = 1.0003 +- 0.007 against 1."""
    R, h = 1.0, 1.4
    r = ev.evolve(_circle_bridge(R, h, math.pi * R * R * h, 1.0), COARSE, fd=("gap",))
    assert r.force_z.value == pytest.approx(-math.pi, abs=3 * r.force_z.uncertainty + 2e-3)
    assert r.pressure.value == pytest.approx(1.0, abs=3 * r.pressure.uncertainty + 2e-3)
    fd = r.fd["gap"]["force"]
    # energetic and Laplace + tension formulations agree (sec. 4.2.1, appendix B)
    assert fd.value == pytest.approx(r.force_z.value, abs=2 * (fd.uncertainty + r.force_z.uncertainty))
    assert r.tension_force_z.value == pytest.approx(-2 * math.pi, rel=3e-3)
    assert r.energy.value == pytest.approx(2 * math.pi * R * h, rel=1e-3)


@needs_evolver
def test_catenoid_has_no_pressure_and_force_minus_two_pi_a_gamma():
    """Catenoid between rings (dp = 0 benchmark, sec. 4.3.3): r = a cosh((z - h/2)/a),
    F = -2 pi a gamma. Measured (R = 1, h = 1): F = -5.320 +- 0.015 against -5.330,
    dp = 0.005 +- 0.013."""
    from scipy.optimize import brentq

    h = 1.0
    a = brentq(lambda a: a * math.cosh(h / (2 * a)) - 1.0, 0.6, 1.0)   # the stable branch
    V = math.pi * a * a / 2 * (h + a * math.sinh(h / a))
    r = ev.evolve(_circle_bridge(1.0, h, V, 1.0), COARSE)
    assert r.force_z.value == pytest.approx(-2 * math.pi * a, abs=3 * r.force_z.uncertainty + 5e-3)
    assert abs(r.pressure.value) < 3 * r.pressure.uncertainty + 5e-3


@needs_evolver
@pytest.mark.parametrize("gap_um", [100.0, 130.0])
def test_pinned_bridge_agrees_with_the_projects_solver(gap_um):
    """Fig. 4.19's case (R = 100 um, V = pi nL, gamma = 72 mN/m): the Evolver force against
    the exact axisymmetric solver (analysis.pinned). Measured: h = 100 um -22.33 +- 0.45 uN vs
    -22.62; h = 130 um -31.745 +- 0.04 uN vs -31.775. Stiffness k_z = dF/dz (4.40) within 3 %."""
    R, V, g, h = 100e-6, math.pi * 1e-12, 0.072, gap_um * 1e-6
    r = ev.evolve(_circle_bridge(R, h, V, g), COARSE, fd=("gap",))
    sol = pinned.solve_bridge(R, h, V, g)
    assert r.force_z.value == pytest.approx(sol.force, abs=3 * r.force_z.uncertainty + 0.2e-6)
    assert r.pressure.value == pytest.approx(sol.pressure, abs=3 * r.pressure.uncertainty + 2.0)
    kz = -r.fd["gap"]["stiffness"].value                 # -d2E/dh2 = dF/dh
    assert kz == pytest.approx(pinned.bridge_stiffness(R, h, V, g),
                               abs=3 * r.fd["gap"]["stiffness"].uncertainty + 0.03 * abs(kz) + 5e-3)


# --- lateral benchmarks (sec. 4.3.5) ----------------------------------------------------------

@needs_evolver
def test_circular_pads_small_shift_stiffness_is_eq_4_61():
    """Fig. 4.29's case (R = 50 um, h = 70 um, gamma = 0.325 N/m, V = pi R^2 h): at s = 0 the
    Evolver stiffness d2E/ds2 against k_c = pi R gamma / h (4.61) = 0.7293 N/m. Measured:
    0.7303 +- 0.0014 N/m (0.14 %). For a cylinder the m = 1 perturbation's second variation
    is exactly that of the sheared cylinder, so eq. 4.61 is exact at small shifts."""
    R, h, g = 50e-6, 70e-6, 0.325
    r = ev.evolve(_circle_bridge(R, h, math.pi * R * R * h, g), COARSE, fd=("shift",))
    k = r.fd["shift"]["stiffness"]
    kc = lateral.circular_lateral_stiffness(R, h, g)
    assert k.value == pytest.approx(kc, abs=3 * k.uncertainty + 0.005 * kc)
    assert abs(r.fd["shift"]["force"].value) < 1e-9     # no force at s = 0


@needs_evolver
def test_circular_pads_large_shift_force_falls_below_eq_4_58():
    """Fig. 4.29's discrepancy: the minimal surface is not the sheared cylinder of eq. 4.55,
    so its energy, hence its restoring force, falls below eq. 4.58 as the shift grows.
    Measured at s = 50 um: -29.09 +- 0.002 uN (energy difference) and -29.12 uN (pressure +
    tension) against -31.12 uN (eq. 4.58, 6.5 % more) and -36.46 uN (eq. 4.60)."""
    R, h, g, s = 50e-6, 70e-6, 0.325, 50e-6
    r = ev.evolve(_circle_bridge(R, h, math.pi * R * R * h, g, shift=s), COARSE, fd=("shift",))
    f = r.fd["shift"]["force"]
    f458 = float(lateral.circular_lateral_force(R, h, g, s))
    assert 0.97 * f458 < f.value < 0.90 * f458           # 3-10 % weaker than eq. 4.58
    assert f.value == pytest.approx(f458, rel=0.10)
    # the two force methods agree (energy difference vs pressure + tension on the mesh)
    assert r.force_x.value == pytest.approx(f.value, rel=3e-3)
    # and the energy lies below the sheared cylinder's (4.57), which has the same volume
    from scipy.integrate import quad

    e457 = g * R * h * quad(lambda t: math.sqrt(1 + (math.cos(t) * s / h) ** 2), 0, 2 * math.pi)[0]
    assert r.energy.value < e457 + 3 * r.energy.uncertainty


@needs_evolver
def test_square_pads_stiffness_against_eq_4_65():
    """Fig. 4.31's case (c = 500 um, h = 100 um, gamma = 0.325 N/m, V = c^2 h): the Evolver
    stiffness at s = 0 against k_s = 2 c gamma / h (4.65) = 3.25 N/m. Measured: 2.927 +- 0.004
    N/m with 16 segments (2.921 with four levels): eq. 4.65 is 10 % stiffer, the prism of fig.
    4.30 not having a constant curvature (its corners relax)."""
    c, h, g = 500e-6, 100e-6, 0.325
    pad = ev.Pad("square", c)
    r = ev.evolve(ev.Bridge(pad, pad, h, c * c * h, g), ev.Schedule(segments=16, levels=3),
                  fd=("shift",))
    k = r.fd["shift"]["stiffness"]
    ks = lateral.square_lateral_stiffness(c, h, g)
    assert 0.85 * ks < k.value < 0.95 * ks
    assert k.uncertainty < 0.01 * ks


@needs_evolver
def test_tilt_and_gravity_run_and_the_two_force_methods_agree():
    """A 5 deg tilt of the upper pad and gravity (water, R = 1 mm, h = 1 mm, V = pi uL): the
    pressure + tension force and -dE/dh agree; gravity adds about rho g V / 2 of pull."""
    R, h, g = 1e-3, 1e-3, 0.072
    V = math.pi * R * R * h
    r = ev.evolve(_circle_bridge(R, h, V, g, tilt=math.radians(5), density=1000.0), COARSE,
                  fd=("gap",))
    fd = r.fd["gap"]["force"]
    assert fd.value == pytest.approx(r.force_z.value, abs=2 * (fd.uncertainty + r.force_z.uncertainty))
    weight = 1000.0 * 9.81 * V / 2
    assert r.force_z.value == pytest.approx(-math.pi * R * g - weight, rel=0.05)


@needs_evolver
def test_plane_contact_angle_is_honoured():
    """Plane/plane with 90 deg contact angles is a cylinder (F = -pi r gamma, dp = gamma/r)."""
    r0, h = 1.0, 0.5
    b = ev.Bridge(ev.Plane(math.pi / 2), ev.Plane(math.pi / 2), h, math.pi * r0 * r0 * h, 1.0)
    r = ev.evolve(b, COARSE)
    assert r.pressure.value == pytest.approx(1.0, abs=3 * r.pressure.uncertainty + 3e-3)
    assert r.force_z.value == pytest.approx(-math.pi, abs=3 * r.force_z.uncertainty + 5e-3)


@needs_evolver
def test_timeout_and_cache(tmp_path):
    b = _circle_bridge(1.0, 1.0, math.pi, 1.0)
    with pytest.raises(SolverFailed, match="did not finish"):
        ev.evolve(b, ev.Schedule(segments=8, levels=3, timeout=0.01))
    first = ev.evolve(b, ev.Schedule(segments=8, levels=2), cache_dir=str(tmp_path))
    again = ev.evolve(b, ev.Schedule(segments=8, levels=2), cache_dir=str(tmp_path))
    assert not first.cached and again.cached
    assert again.force_z.value == first.force_z.value


@needs_evolver
def test_cli_lateral_prints_units_and_uncertainties(capsys, tmp_path, monkeypatch):
    from capillab.daq.cli import main

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    code = main(["model", "lateral", "--pad", "circle", "--radius", "50um", "--gap", "70um",
                 "--surface-tension", "0.325", "--shift", "0:20um:2", "--levels", "2"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "uN" in out and "N/m" in out and "+-" in out and "4.58" in out
    lines = [ln for ln in out.splitlines() if ln.strip().startswith("20.00")]
    assert len(lines) == 1
    assert float(lines[0].split()[1]) == pytest.approx(-14.0, abs=0.2)
