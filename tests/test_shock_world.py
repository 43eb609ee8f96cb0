"""The shock-absorber world's own physics and the analysis's fits, without instruments
(Lambert 2010, sec. 5.6: figures 5.28-5.33, Table 5.1)."""
import math

import numpy as np
import pytest

from capillab.analysis import shock_absorber as sa
from capillab.simulators.kinematics import Axis
from capillab.simulators.shock_world import FlexureAxis, Setting, ShockWorld, ShockWorldConfig


def make_world(seed=7):
    az = Axis(0.9e-3, 1e-3, 1.0, 0.0, 25e-3)
    ax = Axis(0.9e-3, 1e-3, 1.0, 0.0, 25e-3)
    return ShockWorld(ShockWorldConfig(), az, ax, seed=seed), az, ax


def put(axis, position):
    axis.move(0.0, position)
    axis._duration = 0.0          # an instantaneous (static) move: the world is rate-independent


def sweep(world, contact, axis, zs):
    out = []
    for z in zs:
        put(axis, contact.s0 + z)
        world.advance()
        out.append((contact.force, contact.setting.u, contact.flexure.p))
    return np.array(out)


def test_axial_setting_holds_to_the_threshold_then_slides_and_unloads_lower():
    """Fig. 5.30: no motion below F0 + F_f; on the way down the force is lower by 2 F_f at the
    same setting displacement; the seat brings it back to zero."""
    world, az, _ = make_world()
    c = world.axial
    st, k = c.setting, c.flexure.k
    up = np.arange(0, 60e-6, 1e-6)
    load = sweep(world, c, az, up)
    stuck = load[:, 1] == 0
    assert np.all(load[stuck, 0] <= st.F0 + st.Ff + 1e-9)
    moving = load[:, 1] > 0
    assert np.allclose(load[moving, 0], st.F0 + st.ks * load[moving, 1] + st.Ff, rtol=1e-6)
    unload = sweep(world, c, az, up[::-1])
    sliding_back = (unload[:, 1] > 0) & (np.diff(np.r_[unload[0, 1], unload[:, 1]]) < 0)
    assert sliding_back.sum() > 10
    assert np.allclose(unload[sliding_back, 0], st.F0 + st.ks * unload[sliding_back, 1] - st.Ff, rtol=1e-6)
    assert unload[-1, 1] == 0.0 and st.recentring_error() == 0.0
    # the flexure's play: the tip is h/2 off the elastic line on each branch
    assert load[moving, 2] == pytest.approx(load[moving, 0] / k - c.flexure.h / 2, abs=1e-12)


def test_radial_setting_stops_short_of_the_centre_after_a_shock():
    """The centring cone's push falls below the friction near the centre: after a shock to the
    stop the setting rests at R^-1(F_f), the truth's recentring error."""
    world, _, ax = make_world()
    c = world.radial
    st = c.setting
    sweep(world, c, ax, [-20e-6, 0.0, 80e-6])
    assert st.u == pytest.approx(st.travel)
    sweep(world, c, ax, [0.0, -50e-6])
    assert c.force == 0.0
    e = world.truth["recentering_error"]
    assert st.u == pytest.approx(e) and 0.3e-6 < e < 3e-6
    assert st.restoring(e) == pytest.approx(st.Ff)


def test_setting_and_flexure_building_blocks():
    st = Setting(0.3, 8e3, 0.03, 40e-6)
    assert st.position_for(0.2) == 0.0 and st.position_for(0.3 + 8e3 * 10e-6) == pytest.approx(10e-6)
    assert st.position_for(10.0) == st.travel                      # the stop takes the rest
    st.u = 5e-6
    assert st.after(0.3 + 8e3 * 5e-6) == 5e-6                      # within the friction: sticks
    fx = FlexureAxis(16.6e3, 2e-6)
    assert fx.deflection(1.66) == pytest.approx(100e-6 - 1e-6)
    fx.p = 100e-6 - 1e-6
    assert fx.deflection(1.66 - 16.6e3 * 1e-6) == fx.p             # inside the play: no motion


def test_calibration_fit_recovers_the_world_flexure():
    """Masses on z, up then down, read through the world's lasers (noise, cross-talk,
    roughness): the fit gives k_z, the play and the cross-talk within 3 reported sigmas."""
    world, _, _ = make_world(seed=11)
    masses = [0, 0.02, 0.05, 0.1, 0.2, 0.1, 0.05, 0.02, 0.0]
    rows = []
    for j, m in enumerate(masses):
        world.hang_mass(m)
        rz, rx = world.readings(64)
        rows.append((m * sa.G, rz.mean(), rx.mean(), j < 5))
    f, dz, dx, load = (np.array(c) for c in zip(*rows[1:]))
    fit = sa.fit_flexure_axis(f, dz, dx, load)
    t = world.truth
    assert abs(fit["stiffness"] - t["stiffness_z"]) < 3 * fit["stiffness_std"]
    assert abs(fit["hysteresis"] - t["hysteresis_z"]) < 3 * fit["hysteresis_std"] + 0.05e-6
    assert abs(fit["cross_talk"] - t["cross_talk_zx"]) < 3 * fit["cross_talk_std"]
    assert fit["stiffness_std"] / fit["stiffness"] < 2e-3
    with pytest.raises(ValueError, match="wrong way"):
        sa.fit_flexure_axis(f, -dz, dx, load)
    with pytest.raises(ValueError):
        sa.fit_flexure_axis(-f, dz, dx, load)
    with pytest.raises(ValueError, match="unload"):
        sa.fit_flexure_axis(f, dz, dx, np.ones_like(load))
    with pytest.raises(ValueError):
        world.hang_mass(-1e-3)


def test_characteristic_fit_on_exact_lines_and_sliding_selection():
    u = np.linspace(5e-6, 15e-6, 8)
    fit = sa.fit_characteristic(u, 0.4 + 8e3 * u, u, 0.34 + 8e3 * u + 1e-6 * np.sin(np.arange(8)))
    assert fit["stiffness"] == pytest.approx(8e3, rel=1e-3)
    assert fit["load"] == pytest.approx(0.4, abs=1e-5) and fit["gap"] == pytest.approx(0.06, abs=1e-5)
    assert math.sqrt(fit["gap_var"]) < 1e-5
    with pytest.raises(ValueError, match="too few"):
        sa.fit_characteristic(u[:1], u[:1], u, u)
    assert sa.sliding(np.array([0, 0, 0.2e-6, 1.5e-6, 3e-6]), 1.0).tolist() == [False, False, False, True, True]


class PolledLaser:
    """A DisplacementSensor polled one reading at a time (an LK-G on its serial link), here
    looking at the world's laser output."""

    def __init__(self, world, axis):
        self.world, self.axis, self.name = world, axis, f"laser_{axis}"

    def read(self) -> float:
        rz, rx = self.world.readings(1)
        return float((rz if self.axis == "z" else rx)[0])


class WorldOperator:
    def __init__(self, world):
        self.world = world

    def perform(self, message, action, params):
        if action:
            getattr(self.world, action)(**params)


def test_calibrate_flexure_on_polled_sensors_without_a_buffered_input(simulated_time):
    """Roles sensor_z/sensor_x are any DisplacementSensor; without a daq the protocol polls them.
    The recorded readings, analysed as a run, give the world's k_z within 3 sigma."""
    from fakes import FakeInstruments, FakeRecorder

    from capillab.daq.engine import RunContext
    from capillab.daq.settings import resolve_settings
    from capillab.protocols.shock_absorber import CalibrateFlexure

    world, _, _ = make_world(seed=3)
    settings = resolve_settings(CalibrateFlexure.SETTINGS, {"samples": 8, "settle": 0.0})
    proto = CalibrateFlexure(settings)
    rec = FakeRecorder()
    ctx = RunContext(FakeInstruments(sensor_z=PolledLaser(world, "z"), sensor_x=PolledLaser(world, "x")), rec,
                     settings, {}, operator=WorldOperator(world))
    proto.run(ctx)
    masses = [e for e in rec.events if e[0] == "mass"]
    assert len(masses) == 2 * (2 * len(proto.masses) - 1)
    assert len(rec.samples["dz"]) == 8 * len(masses)
    assert world.gravity_axis == "z" and world.mass == 0.0          # the bench set back
    # the z-axis readings, mass by mass, fitted as the analysis does
    z_rows = [e for e in masses if e[2].startswith("z")]
    dz = np.array([v for _, v in rec.samples["dz"]]).reshape(len(masses), 8).mean(axis=1)
    dx = np.array([v for _, v in rec.samples["dx"]]).reshape(len(masses), 8).mean(axis=1)
    n = len(z_rows)
    fit = sa.fit_flexure_axis([e[3] * sa.G for e in z_rows][1:], dz[1:n], dx[1:n],
                              [e[2].endswith("load") and not e[2].endswith("unload") for e in z_rows][1:])
    assert abs(fit["stiffness"] - world.truth["stiffness_z"]) < 3 * fit["stiffness_std"]
