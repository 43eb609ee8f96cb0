"""The simulated worlds' own physics (simulators.physics_*) against analytic limits of Lambert
2010 and, as the independent check, against the analysis solvers (tests may import both)."""
import math
import time

import numpy as np
import pytest

from capillab.analysis import axial_dynamics, lateral, liquids, nonpinned
from capillab.simulators import physics_axial as pa
from capillab.simulators import physics_lateral, physics_liquid
from capillab.simulators.physics_parts import SPREADS, Parts

TH = math.radians(30)


def test_pinned_cylinder_gives_minus_pi_r_gamma():
    """Lambert 2010 sec. 4.3.3: the cylindrical bridge (V = pi R^2 h) pulls with -pi R gamma,
    its pressure is gamma / R and its contact angle 90 deg."""
    R, h, g = 0.75e-3, 0.25e-3, 0.0211
    sol = pa.pinned_bridge(R, h, math.pi * R * R * h, g)
    assert sol["force"] == pytest.approx(-math.pi * R * g, rel=1e-8)
    assert sol["pressure"] == pytest.approx(g / R, rel=1e-7)
    assert sol["contact_angle"] == pytest.approx(90.0, abs=1e-4)
    # a smaller volume gives a neck, an acute apparent angle and a stronger pull
    thin = pa.pinned_bridge(R, h, 0.8 * math.pi * R * R * h, g)
    assert thin["neck"] < R and thin["contact_angle"] < 90 and thin["force"] < sol["force"]


def test_sphere_plane_tends_to_israelachvili_for_small_volumes():
    """Lambert 2010 eqs. 4.8 / 4.34 (and C.1): at contact F -> -4 pi R gamma cos(theta) as V -> 0."""
    limit = -4 * math.pi * math.cos(TH)
    errors = []
    for v in (1e-2, 1e-3, 1e-4):
        x = pa._contact(v, TH, TH)
        D, vol, F = pa._eval(x, TH, TH)
        assert abs(D) < 1e-9 and vol == pytest.approx(v, rel=1e-8)
        errors.append(abs(F / limit - 1))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.03


def test_sphere_plane_law_agrees_with_the_analysis_solver():
    """The world's law (z-integration, continuation, fold) against analysis.nonpinned (arc length,
    double shooting): forces within 0.2 % at gaps up to 3/4 of rupture and the rupture gap within
    0.5 % (measured: 1e-8 at contact, < 5e-4 elsewhere, 0.15 % at rupture)."""
    R, V, g = 0.5e-3, 5e-11, 0.072
    gaps, forces, rupture, split = pa.cached_sphere_plane_curve(V / R ** 3, TH, TH)
    sphere = nonpinned.Sphere(R)
    for u in (0.0, 0.25, 0.5, 0.75):
        D = u * rupture
        ours = float(np.interp(D, gaps, forces)) * g * R
        theirs = nonpinned.solve_meniscus(sphere, D * R, V, g, TH, TH).force
        assert ours == pytest.approx(theirs, rel=2e-3), u
    theirs = nonpinned.rupture_distance(sphere, V, g, TH, TH, tol=1e-3)
    assert rupture * R == pytest.approx(theirs, rel=5e-3)
    assert 0.5 < split < 1.0          # most of the liquid stays on the flat component


def test_pinned_k_b_m_agree_with_the_closed_forms():
    """Stiffness by the world's finite differences of its own solutions, b and m by its
    radial finite-volume grid, against Lambert 2010 eqs. 4.44-4.46 as analysis computes them."""
    R, h = 0.75e-3, 0.25e-3
    liq = liquids.liquid("R47V500")
    V = math.pi * R * R * h
    k, _, _ = pa.pinned_stiffness(R, h, V, liq.surface_tension)
    b, m = pa.squeeze_film(R, h, liq.viscosity, liq.density)
    kv = axial_dynamics.kelvin_voigt(R, h, V, liq.surface_tension, liq.viscosity, liq.density)
    assert k == pytest.approx(kv["stiffness"], rel=1e-4)
    assert b == pytest.approx(1.5 * math.pi * liq.viscosity * R ** 4 / h ** 3, rel=1e-3)
    assert m == pytest.approx(kv["mass"], rel=1e-3)
    assert b == pytest.approx(kv["damping"], rel=1e-3)


def test_lateral_force_is_the_tabulated_minimal_surface():
    """The world's force is Surface Evolver's minimal surface (simulators/
    lateral_minimal_surface.json, made by tools/lateral_minimal_surface.py), not eq. 4.58: the
    small-shift stiffness is pi R gamma / h (4.61) within the table's uncertainty (measured
    5e-5: exact there, the cylinder's m = 1 Jacobi field being linear along the axis); at
    large shifts the force falls below eq. 4.58 (measured at s = h: 0.16 % for h/R = 0.1, 8.9 %
    for h/R = 1); the table's nodes are reproduced, the force is odd and continuous into the
    ruled-surface far field."""
    R, h, g = 4.7e-3, 0.5e-3, 0.0211
    s, f, k = physics_lateral.force_table(R, h, g, s_max=4 * R)
    k_u = physics_lateral.small_shift_stiffness(R, h, g)[1]
    assert k == pytest.approx(math.pi * R * g / h, abs=3 * k_u)
    assert 0 < k_u < 2e-3 * k
    table = physics_lateral.load_table()
    j = table["gap_ratio"].index(1.0)
    for i in (3, 10):
        x = table["shift_ratio"][i]
        ours = physics_lateral.minimal_surface_force(1e-3, 1e-3, g, [x * 1e-3])[0]
        assert ours == pytest.approx(g * 1e-3 * table["force"][j][i], rel=1e-9)
    thin = physics_lateral.minimal_surface_force(R, 0.1 * R, g, [0.1 * R])[0]
    assert thin / float(lateral.circular_lateral_force(R, 0.1 * R, g, 0.1 * R)) == pytest.approx(0.9984, abs=1e-3)
    thick = physics_lateral.minimal_surface_force(R, R, g, [R, -R])
    assert thick[0] / float(lateral.circular_lateral_force(R, R, g, R)) == pytest.approx(0.911, abs=5e-3)
    assert thick[1] == pytest.approx(-thick[0], rel=1e-12)
    edge = 1.2 * h
    near = physics_lateral.minimal_surface_force(R, h, g, [edge * (1 - 1e-9), edge * (1 + 1e-9)])
    assert near[1] == pytest.approx(near[0], rel=1e-6)
    assert np.all(np.diff(f[s > 0]) < 0)                 # the restoring force grows with the shift
    with pytest.raises(ValueError, match="h/R"):
        physics_lateral.minimal_surface_force(R, 3 * R, g, [0.0])


def test_drop_heights():
    """A drop on a huge sphere is a sessile drop on a plane; more liquid stands higher."""
    V = 5e-11
    flat = pa.sessile_drop_height(V, TH)
    assert pa.spherical_drop_height(1.0, V, TH) == pytest.approx(flat, rel=1e-3)
    assert pa.spherical_drop_height(0.5e-3, 2 * V, TH) > pa.spherical_drop_height(0.5e-3, V, TH)
    assert pa.sessile_drop_height(0.0, TH) == 0.0


def test_evaporation_water_fast_oil_never():
    water, oil = liquids.liquid("water"), liquids.liquid("R47V500")
    rate = physics_liquid.evaporation_rate("water", water.density, 5e-11)
    assert 0.001 < rate / 5e-11 < 0.05                  # a 50 nl water drop lasts minutes
    assert physics_liquid.evaporation_rate("R47V500", oil.density, 5e-11) == 0.0
    assert physics_liquid.evaporation_rate("isopropanol", 768.0, 5e-11) > rate


def test_parts_are_drawn_per_seed():
    a, b, c = Parts(1), Parts(1), Parts(2)
    va, vb, vc = (p.draw("beam_stiffness", 5.0) for p in (a, b, c))
    assert va == vb != vc
    assert abs(va / 5.0 - 1) <= 2.5 * SPREADS["beam_stiffness"]
    assert a.truth()["seed"] == 1 and a.truth()["parts"]["beam_stiffness"]["true"] == va


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _run_to(world, clock, t_end, dt=0.01):
    while clock.t < t_end:
        clock.t += dt
        world.advance()


def test_pull_off_world_jump_in_hysteresis_rupture_split_and_evaporation():
    from capillab.simulators.world import PullOffWorld, PullOffWorldConfig

    clock = Clock()
    w = PullOffWorld(PullOffWorldConfig(), clock=clock)
    cfg = w.cfg
    jump = w.formation_gap()
    assert jump == pytest.approx(w.truth["jump_in_gap"])
    # the drop's own cap height on the sphere (advancing angle), not a scripted fraction of rupture
    assert jump == pytest.approx(pa.spherical_drop_height(
        cfg.sphere_radius, cfg.volume, math.radians(cfg.theta_sphere_advancing_deg)), rel=1e-12)
    w.stage.move(clock.t, cfg.contact_position - 20e-6)              # down into contact
    formed_at = None
    while w.stage.moving(clock.t):
        clock.t += 0.005
        w.advance()
        if w.bridged and formed_at is None:
            formed_at = w.cycles[-1]["jump_in_gap"]
    assert formed_at == pytest.approx(jump, abs=2e-6)                # the drop touched
    v0 = w.volume
    f_adv = w.advancing.force(0.1e-3, v0)
    f_rec = w.receding.force(0.1e-3, v0)
    assert f_rec < f_adv < 0                                          # receding pulls harder
    w.stage.move(clock.t, cfg.contact_position + 0.6e-3)             # retract
    _run_to(w, clock, clock.t + 1.5)
    assert not w.bridged and [k for _, k in w.events] == ["bridge-formed", "rupture"]
    row = w.cycles[-1]
    assert row["volume_at_rupture"] < v0 < cfg.volume                # water evaporated
    assert w.v_plane + w.v_sphere == pytest.approx(row["volume_at_rupture"], rel=1e-12)
    assert w.v_plane == pytest.approx(row["transferred_fraction"] * row["volume_at_rupture"])
    assert w.formation_gap() != pytest.approx(jump, rel=1e-3)        # two drops now


def test_lateral_world_is_cheap():
    """Issue 13: at most 0.2 CPU-s per simulated second (block stepping; measured ~0.01)."""
    from capillab.simulators.lateral_world import LateralWorld

    clock = Clock()
    w = LateralWorld(clock=clock)
    w.release(0.5e-3)
    t0 = time.process_time()
    w.advance_to(5.0)
    cost = (time.process_time() - t0) / 5.0
    assert cost < 0.1
    x = w.history.at(np.linspace(0.5, 5.0, 200), "x")
    assert np.all(np.isfinite(x)) and np.max(np.abs(x)) < 0.5e-3
