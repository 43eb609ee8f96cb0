"""Surface Evolver under tips (analysis.evolver.Tip): a sphere or an ellipsoid of revolution
over a plane, its wetted cap meshed with the wetting tension -gamma cos(theta), tilted by the
seed's angle u (Lambert 2010 sec. 4.4.1, fig. 4.42), and the sphere/sphere bridge of fig. 6.42
by its mirror symmetry (a sphere over a plane at 90 deg, half the gap, half the volume).

The meshes are coarse (8 segments): the axisymmetric check uses three levels (about 25 s),
the others two (a few seconds each), whose uncertainty is the order-2 estimate.
"""
import math

import pytest
from test_evolver import needs_evolver

from capillab.analysis import evolver as ev
from capillab.analysis import nonpinned, pair_forces
from capillab.analysis.errors import ModelError

TWO = ev.Schedule(segments=8, levels=2, tolerance=1e-8, hessian_steps=10)
TH = math.radians(20)


def test_tip_geometry_puts_the_lowest_point_at_the_gap():
    tip = ev.Tip(2.0, 4.0, TH)
    for tilt in (0.0, math.radians(10)):
        xs = [0.5 + 0.01 * i for i in range(-200, 201)]
        zs = [float(tip.height(x, 0.0, 0.1, 0.5, tilt)) for x in xs]
        low = min(range(len(zs)), key=zs.__getitem__)
        assert zs[low] == pytest.approx(0.1, abs=1e-4) and xs[low] == pytest.approx(0.5, abs=0.011)
    with pytest.raises(ModelError):
        ev.Bridge(ev.Pad("circle", 1.0), tip, 0.1, 0.05, 1.0)      # a tip bridges to a plane
    with pytest.raises(ModelError):
        ev.Tip(1.0, 1.0, math.radians(95))


@needs_evolver
def test_sphere_over_plane_agrees_with_the_axisymmetric_solver():
    """Sphere R = 1, plane, 20 deg on both, V = 0.05, gap 0.1 (gamma = 1) against
    analysis.nonpinned's double shooting. Measured: F = -4.7098 +- 0.021 against -4.7007
    (0.2 %), pressure -7.480 against -7.487."""
    b = ev.Bridge(ev.Plane(TH), ev.Tip(1.0, 1.0, TH), 0.1, 0.05, 1.0)
    r = ev.evolve(b, ev.Schedule(segments=8, levels=3, tolerance=1e-8, hessian_steps=10))
    sol = nonpinned.solve_meniscus(nonpinned.Sphere(1.0), 0.1, 0.05, 1.0, TH, TH)
    f = r.fd["gap"]["force"]
    assert f.value == pytest.approx(sol.force, abs=2 * f.uncertainty)
    assert f.uncertainty < 0.01 * abs(sol.force)
    assert r.pressure.value == pytest.approx(sol.pressure, abs=2 * r.pressure.uncertainty + 0.01)


@needs_evolver
def test_tilt_leaves_a_sphere_alone_and_pulls_harder_on_a_tilted_spheroid():
    """A tilted sphere is the same sphere (measured: every level's force equal to 1e-9); a
    prolate tip of apex radius 1 (a = 2, c = 4) wets a flatter surface once tilted, so its
    pull grows with the tilt (Lambert 2010 sec. 4.4.1: "the force can be varied using tip
    tilting"). Measured at two levels: -4.698 (0 deg), -4.754 (10 deg); the unit sphere -4.628."""
    sphere = [ev.evolve(ev.Bridge(ev.Plane(TH), ev.Tip(1.0, 1.0, TH), 0.1, 0.05, 1.0, tilt=math.radians(u)),
                        TWO).fd["gap"]["force"] for u in (0.0, 10.0)]
    assert sphere[1].levels == pytest.approx(sphere[0].levels, rel=1e-7)
    tip = [ev.evolve(ev.Bridge(ev.Plane(TH), ev.Tip(2.0, 4.0, TH), 0.1, 0.05, 1.0, tilt=math.radians(u)),
                     TWO).fd["gap"]["force"] for u in (0.0, 10.0)]
    # compare level by level: the same mesh, so the discretisation error largely cancels
    assert tip[1].levels[-1] < tip[0].levels[-1] - 0.005 * abs(tip[0].levels[-1])     # measured 1.2 %
    assert tip[0].levels[-1] < sphere[0].levels[-1]        # flatter than its apex sphere away from it


@needs_evolver
@pytest.mark.parametrize("gap, soulie_agreement", [(0.0, 0.15), (100e-6, 0.06)])
def test_fig_6_42_soulie_against_evolver(gap, soulie_agreement):
    """Fig. 6.42's case: two grains R = 1 mm, theta = 0, V = 1e-10 m^3, gamma = 72 mN/m, by the
    mirror plane (90 deg, gap / 2, V / 2). Measured at two levels: gap 0: Evolver -0.354 +-
    0.013 mN, Soulie's eq. 6.13 -0.389 (10 %), eq. 4.9 -0.452; gap 100 um: -0.265 +- 0.007 mN,
    Soulie -0.273 (3 %), eq. 4.9 -0.286. Soulie's law is a fit to numerical bridges; at these
    coarse meshes the agreement is the stated fraction, Evolver's force lying below Soulie's."""
    R, V, g = 1e-3, 1e-10, 0.072
    r = ev.evolve(ev.Bridge(ev.Plane(math.pi / 2), ev.Tip(R, R, 0.0), gap / 2, V / 2, g), TWO)
    f = r.fd["gap"]["force"]
    soulie = float(pair_forces.soulie(R, R, gap, V, 0.0, g))
    closed = float(pair_forces.sphere_sphere(R, R, gap, V, 0.0, g))
    assert f.value == pytest.approx(soulie, rel=soulie_agreement)
    assert abs(f.value) < abs(closed)                      # eq. 4.9 overestimates the pull
    assert f.value < 0 and f.uncertainty < 0.05 * abs(f.value)
