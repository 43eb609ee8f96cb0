"""afm-pull-off and calibrate-lever end to end on the simulated nanonewton bench (in-process
sessions), each compared with the world's truth: the stiffness drawn in the seed's 0.75-1.40 k_m,
the lever's true sensitivity, the pull-off force of every contact and its slope against RH."""
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from shared_runs import shared_run

from capillab.daq.session import RunRequest, run_session

KEYS = ("humidity", "pull_off_force", "pull_off_force_std", "model_pull_off_force", "slope", "slope_std",
        "model_slope", "cantilever_stiffness", "deflection_sensitivity")


def run(tmp_path, protocol, **overrides):
    req = RunRequest(protocol=protocol, sim=True, out_dir=str(tmp_path),
                     overrides={k: str(v) for k, v in overrides.items()})
    out = run_session(req)
    assert out.status == "completed", out.reason
    assert out.analysis_error is None, out.analysis_error
    with h5py.File(out.run_file, "r") as f:
        truth = json.loads(f.attrs["simulation_truth"])
    return out.analysis, truth


@pytest.fixture(scope="module")
def mfc_run(tmp_path_factory):
    # shared (tests/shared_runs.py): also the every-protocol file checks' afm-pull-off run
    out = shared_run(tmp_path_factory, "afm-pull-off", None, {})
    assert out.status == "completed", out.reason
    assert out.analysis_error is None, out.analysis_error
    with h5py.File(out.run_file, "r") as f:
        truth = json.loads(f.attrs["simulation_truth"])
    return out.analysis, truth, Path(out.run_file)


def test_pull_off_against_humidity_matches_the_world(mfc_run):
    a, truth, _ = mfc_run
    for key in KEYS:
        assert key in a, key
    assert a["stiffness_source"] == "thermal noise" and a["sensitivity_source"] == "constant compliance"
    k_true, k_std = truth["stiffness"], a["cantilever_stiffness_std"]
    assert abs(a["cantilever_stiffness"] - k_true) < 3 * k_std and k_std / k_true < 0.1
    assert a["cantilever_stiffness"] != pytest.approx(truth["stiffness_nominal"], rel=0.01)
    # the constant-compliance slope is the true sensitivity times k_c / (k + k_c): the analysis
    # undoes it with the sample's contact stiffness (within 3 of its reported std, and 0.5 %: the
    # contact's onset is not quite linear)
    assert a["sensitivity_correction"].startswith("slope x (1 + k/k_c)")
    s_err = abs(a["deflection_sensitivity"] - truth["sensitivity"])
    assert s_err < 3 * a["deflection_sensitivity_std"] + 5e-3 * truth["sensitivity"]
    # humidity steps near their targets, kept apart
    assert len(a["humidity"]) == 3 and a["cycles_per_step"] == [2, 2, 2]
    assert np.allclose(a["humidity"], [0.50, 0.67, 0.85], atol=0.02)
    # every cycle's pull-off against the world's contact (the first contact was the force curve)
    contacts = truth["pull_offs"][1:]
    assert len(contacts) == len(a["cycles"]) == 6
    rel_k = k_std / a["cantilever_stiffness"]
    for row, c in zip(a["cycles"], contacts):
        # the snap falls between two samples: within 3 of the reported std (which grows with the
        # sampling interval on a loaded machine), and 1 % for the sensitivity's own error
        assert abs(row["deflection_jump"] - c["deflection_jump"]) < (3 * row["deflection_jump_std"]
                                                                     + 0.01 * c["deflection_jump"])
        assert abs(row["pull_off_force"] / c["pull_off_force"] - 1) < 3 * rel_k + 0.01
        assert row["humidity"] == pytest.approx(c["humidity"], abs=0.01)
    # the slope against RH, against the world's own at the contacts' humidities
    x = [c["humidity"] for c in contacts]
    slope_true = np.polyfit(x, [c["pull_off_force"] for c in contacts], 1)[0]
    assert abs(a["slope"] - slope_true) < 3 * a["slope_std"]
    assert np.sign(a["model_slope"]) == np.sign(slope_true)
    assert slope_true > 0      # the seed's sign (Lambert 2010 fig. 4.41): the elliptical tip and D0
    assert np.allclose(a["model_pull_off_force"], [c["pull_off_force"] for c in contacts[::2]], rtol=0.03)


def test_the_gas_supply_valve_opens_before_the_first_flow_and_closes_after_the_controllers(mfc_run):
    """The normally-closed supply valve (the bench's Numato relay, role gas_valve) is opened
    before any setpoint, and at the end the controllers are stopped first, then the valve."""
    from capillab.analysis.runfile import read_run

    events = read_run(mfc_run[2]).events
    order = [(e.kind, e.detail) for e in events]
    opened = next(i for i, (k, d) in enumerate(order) if k == "step" and "gas_valve opened" in d)
    first_flow = next(i for i, (k, _) in enumerate(order) if k == "flows")
    assert opened < first_flow
    stops = [d.split()[0] for k, d in order if k == "stop"]
    assert stops.index("gas_valve") > max(stops.index("wet_mfc"), stops.index("dry_mfc"))


def test_operator_humidity_and_nominal_stiffness(tmp_path):
    """No MFCs used: the operator sets the humidity (the world's box does it) and the protocol
    waits for a stable reading; without calibration the nominal stiffness and its uncertainty
    (0.75-1.40 k_m, uniform) are carried into the results."""
    a, truth = run(tmp_path, "afm-pull-off", humidity_control="operator", calibrate="false",
                   humidities="60,80", cycles=1)
    assert a["stiffness_source"] == "nominal" and a["cantilever_stiffness"] == pytest.approx(0.8)
    assert a["cantilever_stiffness_std"] == pytest.approx(0.8 * 0.65 / 12 ** 0.5)
    assert np.allclose(a["humidity"], [0.6, 0.8], atol=0.01)
    contacts = truth["pull_offs"]
    ratio = 0.8 / truth["stiffness"] * truth["contact_slope"] / truth["sensitivity_nominal"]
    for f, c in zip(a["pull_off_force"], contacts):
        assert f == pytest.approx(c["pull_off_force"] * ratio, rel=0.02)   # the calibration error shows


def test_calibrate_lever_writes_a_calibration_file(tmp_path):
    a, truth = run(tmp_path, "calibrate-lever")
    assert abs(a["cantilever_stiffness"] - truth["stiffness"]) < 3 * a["cantilever_stiffness_std"]
    text = Path(a["calibration_file"]).read_text()
    assert "[lever]" in text and "stiffness" in text and "sensitivity" in text


def test_bad_settings_are_refused(tmp_path):
    from capillab.daq.errors import ConfigError

    with pytest.raises(ConfigError):
        run_session(RunRequest(protocol="afm-pull-off", sim=True, out_dir=str(tmp_path),
                               overrides={"humidities": "50,120"}))
    with pytest.raises(ConfigError):
        run_session(RunRequest(protocol="afm-pull-off", sim=True, out_dir=str(tmp_path),
                               overrides={"humidity_control": "telepathy"}))
