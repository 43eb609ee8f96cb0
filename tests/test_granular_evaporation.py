"""The drying-slope bench (Lambert 2010, sec. 6.8.2, fig. 6.40): the world's own physics
(simulators.granular_world) against the protocol granular-evaporation and analysis.granular,
over three bench seeds; a simulated day each, sampled coarsely (a weighing every 10 min, a
frame every 20 min: the world steps exactly, so coarse sampling costs only resolution)."""
import json
import math

import h5py
import numpy as np
import pytest
from shared_runs import shared_run
from short_runs import RUNS

from capillab.simulators.granular_world import DryingSlope, draw_config, toroid

COARSE = dict(RUNS)["granular-evaporation"]


@pytest.fixture(scope="module", params=[1, 2, 3])
def day(request, tmp_path_factory):
    # shared (tests/shared_runs.py): seed 1's run is also the every-protocol file checks' one
    out = shared_run(tmp_path_factory, "granular-evaporation", request.param, COARSE)
    assert out.status == "completed" and out.analysis_error is None, (out.reason, out.analysis_error)
    with h5py.File(out.run_file) as f:
        truth = json.loads(f.attrs["simulation_truth"])
    return out.analysis, truth


def _z(value, std, true):
    assert std > 0 and math.isfinite(std)
    return (value - true) / std


@pytest.mark.slow
def test_drying_curve_agrees_with_the_worlds_evaporation(day):
    a, t = day
    e, te = a["evaporation"], t["evaporation"]
    wet = t["wetting_time"]
    pairs = {"rate": te["rate"], "rate_water_content": te["rate_water_content"],
             "critical_water_content": te["critical_water_content"],
             "critical_time": te["critical_time"] - wet,
             "equilibrium_water_content": te["equilibrium_water_content"],
             "falling_rate_time_constant": te["falling_rate_time_constant"],
             "initial_water_content": t["initial_water_content"]}
    for key, true in pairs.items():
        assert abs(_z(e[key], e[f"{key}_std"], true)) < 3, (key, e[key], e[f"{key}_std"], true)
    # the seed's figure 6.40: W from 1.24 % down to about 0.7 % in the run; a rate resolved to 2 %
    assert t["initial_water_content"] == pytest.approx(0.0124, rel=1e-3)
    assert e["rate_std"] < 0.02 * e["rate"] and not a["flags"]


@pytest.mark.slow
def test_failures_and_angle_against_w_agree_with_the_world(day):
    a, t = day
    truth = [f for f in t["failures"] if f["since_wetting"] < 86400]
    assert len(truth) >= 3                                     # the bench has something to find
    assert len(a["failures"]) == len(truth)
    for got, true in zip(a["failures"], truth):
        assert abs(_z(got["time"], got["time_std"], true["since_wetting"])) < 3
        assert abs(_z(got["water_content"], got["water_content_std"], true["water_content"])) < 3
    steps = a["angle_vs_water_content"]
    assert len(steps) == len(truth) + 1
    for got, face in zip(steps, t["faces"]):
        assert abs(_z(got["angle"], got["angle_std"], face["angle_deg"])) < 3, (got, face)
    angles = [s["angle"] for s in steps]
    assert all(b < a_ for a_, b in zip(angles, angles[1:]))    # each fall leaves a gentler face
    assert angles[-1] > t["friction_angle_deg"]                # still held by the last bridges


def test_toroidal_bridge_tends_to_the_contact_limit_and_grows_with_the_gap():
    """Two equal spheres at contact, a vanishing bridge: F -> 2 pi gamma R (the Derjaguin
    limit, Lambert 2010 eq. 4.8 with R* = R/2); at a gap a bridge needs a volume to exist."""
    f, v = toroid(np.array([0.001, 0.05, 0.2]), 0.0)
    assert f[0] == pytest.approx(2 * math.pi, rel=2e-3) and np.all(np.diff(f) < 0) and np.all(np.diff(v) > 0)
    f_gap, _ = toroid(0.01, 0.05)
    assert math.isnan(f_gap)


def test_closed_form_drying_and_culmann_at_each_failure():
    w = DryingSlope(draw_config(5), clock=lambda: 0.0)
    w.load_grains(0.2)
    w.add_water(0.2 * 0.0124)
    tc = w.truth["evaporation"]["critical_time"] - w.t_wet
    assert w.water_content(tc - 1e-6) == pytest.approx(w.water_content(tc + 1e-6), abs=1e-12)
    assert w.water_content(0) == pytest.approx(0.0124)
    for event, face in zip(w.events, w.faces):
        c = w.cohesion(w.bridge_water(event["since_wetting"]))
        assert w.critical_height(face["angle"], c) == pytest.approx(face["height"], rel=1e-3)
    assert w.load(10.0) == pytest.approx(w.cfg.tray_mass + 0.2 * (1 + w.water_content(10.0)))


def test_bad_settings_refused_naming_the_key(tmp_path, capsys):
    from capillab.daq import cli

    code = cli.main(["run", "granular-evaporation", "--sim", "--out", str(tmp_path), "--set", "water_content=0.2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "water_content" in err[0]
    assert not list(tmp_path.glob("*.h5"))


# the weighings of a 90 s served run (W against s since wetting, a 1 mg balance on 0.2 kg of
# grains): four parameters fitted to them once ended in NaN ("array must not contain infs or NaNs")
SHORT_RUN_T = np.array([1.04415, *(5.022075 + 5.0 * np.arange(18))])
SHORT_RUN_W = 0.0124 - 5e-6 * np.array([0, 0, 1, 0, -1, 1, 0, 0, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 1])


def _short_run(rng, rate=9e-8, readability=5e-6, noise=2e-6):
    t = 1.0 + 5.0 * np.arange(19)
    w = 0.0124 - rate * t + noise * rng.standard_normal(len(t))
    return t, readability * np.round(w / readability)


def test_a_run_too_short_for_the_falling_rate_gets_the_constant_rate_line_alone():
    """Lambert 2010, sec. 6.8.2: a run of minutes sees only the constant-rate period. The
    analysis must say so (None for W_c, t_c, W_e, tau and a flag) rather than fit four
    parameters to a line, and the rate it reports must be within its std of the truth."""
    from capillab.analysis.granular import fit_drying

    fit = fit_drying(SHORT_RUN_T, SHORT_RUN_W, 0.2, 2e-10)
    assert fit["model"] == "constant rate only" and "not resolved" in fit["flags"][0]
    assert all(fit[k] is None for k in ("critical_time", "critical_water_content",
                                        "equilibrium_water_content", "falling_rate_time_constant"))
    assert all(math.isfinite(fit[k]) and fit[k] > 0 for k in ("rate_std", "initial_water_content_std"))
    rng = np.random.default_rng(7)
    z, whole = [], 0
    for _ in range(100):
        fit = fit_drying(*_short_run(rng), 0.2, 2e-10)
        whole += fit["model"] != "constant rate only"
        z.append(_z(fit["rate_water_content"], fit["rate_water_content_std"], 9e-8))
    assert whole <= 3 and max(abs(v) for v in z) < 4
    assert 0.7 < float(np.std(z)) < 1.3 and abs(float(np.mean(z))) < 0.3
