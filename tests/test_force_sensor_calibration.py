"""calibrate-force-sensor (issue 13 items 5-6): the FT-S270's resonance and damping ratio from
dry load/release steps, the driver's calibration_file, and the harmonic analysis dividing out
the identified response. The world's sensor is drawn per seed (simulators/physics_parts.py:
resonance 3 %, damping ratio 20 % log-normal about the nominal 6400 Hz / 0.05 of Lambert 2010
sec. 5.2.2; the driver keeps the nominal constants)."""
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from shared_runs import shared_run

from capillab.analysis import harmonic, sensor_dynamics
from capillab.drivers.analog_sensors import SPEC_FTS270
from capillab.simulators.daq_sim import Drift, force_sensor_channel
from capillab.simulators.sensor_world import ForceProbeWorld


class Clock:
    t = 0.0

    def __call__(self):
        return self.t


def _steps(resonance, zeta, rate=500e3, n=4, seed=0, drift=None):
    clock = Clock()
    world = ForceProbeWorld(clock=clock)
    for i in range(n):
        clock.t = 0.01 + 0.05 * i
        world.pluck(0.5e-3, 0.02)
    ch = force_sensor_channel(world.force, 1.0, 0.0, lambda: rate, np.random.default_rng(seed),
                              resonance=resonance, damping_ratio=zeta, drift=drift)
    t = np.arange(int(rate * 0.05 * (n + 0.5))) / rate
    out = np.concatenate([ch(t[i:i + 5000]) for i in range(0, len(t), 5000)])   # in blocks
    return t, out


def test_step_fits_recover_the_simulated_sensor_within_their_stds():
    """Agreement measured between the simulated input's discretised sensor (first-order hold,
    exact poles) and the analog step-response model: within 3 stated standard deviations."""
    for res, zeta in ((6100.0, 0.035), (6650.0, 0.07)):
        t, f = _steps(res, zeta, drift=Drift(0.5e-9, 1e-9, np.random.default_rng(2)))
        r = sensor_dynamics.identify(t, f, 6400.0, 0.05, threshold=1e-4)
        assert r["edges"] == 8
        assert abs(r["resonance"] - res) < 3 * r["resonance_std"]
        assert abs(r["damping_ratio"] - zeta) < 3 * r["damping_ratio_std"]
        assert r["resonance_std"] < 1.0 and r["damping_ratio_std"] < 1e-3   # stds are meaningful


def test_no_steps_is_an_error():
    t = np.arange(20000) / 500e3
    with pytest.raises(ValueError, match="at least two"):
        sensor_dynamics.identify(t, np.random.default_rng(0).normal(0, 5e-6, len(t)), 6400.0, 0.05, 1e-4)


class _AI:
    channels = ("force",)

    def read(self):
        return np.array([2.5])

    def identity(self):
        return {"instrument": "ai"}


def _build(tmp_path, text):
    path = tmp_path / "cal.toml"
    path.write_text(text)
    from capillab.daq.instruments import _load_calibration

    cfg = SPEC_FTS270.config(driver="ft-s270", input="daq", sensitivity="2.5 mV/uN", calibration_file=str(path))
    return SPEC_FTS270.build(cfg, "force", {"input": _AI()}, {"load_calibration": _load_calibration}), path


def test_driver_takes_the_calibration_file(tmp_path):
    ft, path = _build(tmp_path, "[force_sensor]\nresonance = 6234.5\nresonance_std = 0.3\n"
                                "damping_ratio = 0.061\ndamping_ratio_std = 4e-5\n")
    ident = ft.identity()
    assert ident["resonance"] == 6234.5 and ident["damping_ratio"] == 0.061
    assert ident["resonance_std"] == 0.3 and ident["damping_ratio_std"] == 4e-5
    assert ident["calibration"] == f"calibration file {path}"
    assert "resonance" not in ident["assumed"] and "damping_ratio" not in ident["assumed"]
    assert ident["sensitivity"] == 2.5e3                 # no sensitivity in the file: the certificate's
    ft, _ = _build(tmp_path, "[force_sensor]\nresonance = 6234.5\ndamping_ratio = 0.061\nsensitivity = 2541.0\n")
    assert ft.identity()["sensitivity"] == 2541.0
    assert ft.read_force() == pytest.approx(0.0)         # zero 2.5 V at 2.5 V
    with pytest.raises(ValueError, match=r"no \[force_sensor\]"):
        _build(tmp_path, "[beam]\nstiffness = 5.0\n")


class _Run:
    def __init__(self, sensor):
        self._meta = {"instruments": {"force": sensor}}

    def meta(self, key, default=None):
        return self._meta.get(key, default)


def test_the_analysis_says_which_dynamics_it_divides_out(tmp_path):
    nominal = {"resonance": 6400.0, "damping_ratio": 0.05, "assumed": ["resonance", "damping_ratio"]}
    assert harmonic.force_sensor_dynamics(_Run(nominal))["source"] == "nominal"
    loaded = {"resonance": 6300.0, "damping_ratio": 0.06, "calibration": "calibration file /x/c.toml"}
    d = harmonic.force_sensor_dynamics(_Run(loaded))
    assert d["source"] == "/x/c.toml" and d["resonance"] == 6300.0
    path = tmp_path / "c.toml"
    path.write_text("[force_sensor]\nresonance = 6111.0\ndamping_ratio = 0.07\n")
    d = harmonic.force_sensor_dynamics(_Run(nominal), str(path))
    assert d == {"resonance": 6111.0, "damping_ratio": 0.07, "resonance_std": 0.0, "damping_ratio_std": 0.0,
                 "source": str(path)}
    path.write_text("[camera]\npixel_size = 2e-6\n")
    with pytest.raises(ValueError, match="no \\[force_sensor\\]"):
        harmonic.force_sensor_dynamics(_Run(nominal), str(path))


def _calibrate(seed, tmp_path_factory):
    """The calibration run of ``seed`` (4 steps), made once per session and shared by the tests
    that ask for it (tests/shared_runs.py; they only read its files)."""
    out = shared_run(tmp_path_factory, "calibrate-force-sensor", seed, {"steps": 4})
    assert out.status == "completed" and out.analysis_error is None, out.reason
    with h5py.File(out.run_file, "r") as f:
        truth = json.loads(f.attrs["simulation_truth"])
    return out.analysis, truth["parts"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_calibration_recovers_each_seeds_sensor(seed, tmp_path_factory):
    """Agreement measured between the world's drawn sensor and the calibration: within 3 of its
    stated standard deviations (measured: 0.1-1.8 sd with 8 steps, 16 edges)."""
    a, parts = _calibrate(seed, tmp_path_factory)
    true_f, true_z = parts["ft_resonance"]["true"], parts["ft_damping_ratio"]["true"]
    assert abs(a["resonance"] - true_f) <= 3 * a["resonance_std"]
    # the static loads' sensitivity (class-E2 masses): measured 0.01-0.6 sd, sd 0.03 %
    true_s = parts["ft_sensitivity"]["true"]
    assert abs(a["sensitivity"] - true_s) <= 3 * a["sensitivity_std"], (a["sensitivity"], a["sensitivity_std"], true_s)
    assert a["sensitivity_std"] < 1e-3 * a["sensitivity"] and a["sensitivity_driver"] == 2.5e3
    assert abs(true_s - 2.5e3) > 3 * a["sensitivity_std"]            # the certificate is off
    assert abs(a["damping_ratio"] - true_z) <= 3 * a["damping_ratio_std"]
    # the driver's nominal constants are off by more than the calibration's uncertainty
    assert abs(true_z - a["nominal_damping_ratio"]) > 10 * a["damping_ratio_std"]
    text = Path(a["calibration_file"]).read_text()
    assert "[force_sensor]" in text and "damping_ratio_std" in text and "sensitivity_std" in text


@pytest.mark.slow
def test_harmonic_with_the_calibration_recovers_the_mass_better(tmp_path, tmp_path_factory):
    """One seed (5: true damping ratio 0.073 against the nominal 0.05, true sensitivity +3.2 % off
    the certificate's 2.5 mV/uN), a short sweep, analysed twice: with the driver's nominal
    dynamics and certificate sensitivity, and with the calibration file (dynamics and the static
    loads' sensitivity). Against the world's k, b, m. Measured (seed 5): stiffness +3.5 % / +0.3 %
    (sd 1.2 %), damping +3.06 % / -0.08 % (sd 0.07 %: the gain error), mass -6.7 % / +1.0 %
    (sd 1.4 %: the damping ratio's)."""
    from capillab.analysis.runfile import read_run
    from capillab.daq.session import RunRequest, run_session

    cal, _ = _calibrate(5, tmp_path_factory)      # the seed-5 calibration of the test above
    out = run_session(RunRequest("harmonic", sim=True, seed=5, out_dir=str(tmp_path),
                                 overrides={"frequencies": "20:1000:5", "min_duration": 0.1}))
    assert out.status == "completed" and out.analysis_error is None, out.reason
    assert out.analysis["force_sensor_calibration"] == "nominal"
    with h5py.File(out.run_file, "r") as f:
        truth = json.loads(f.attrs["simulation_truth"])
    parts = truth["parts"]
    gain = parts["ft_sensitivity"]["true"] / parts["ft_sensitivity"]["nominal"]
    run = read_run(out.run_file)
    nominal = harmonic.analyze_run(run)
    calibrated = harmonic.analyze_run(run, cal["calibration_file"])
    assert nominal["force_sensor_gain"] == 1.0
    assert calibrated["force_sensor_gain"] == pytest.approx(
        1 / gain, rel=3 * cal["sensitivity_std"] / cal["sensitivity"])
    assert calibrated["force_sensor_calibration"] == cal["calibration_file"]
    assert calibrated["force_sensor_resonance"] == pytest.approx(cal["resonance"])
    err = {name: {k: r[k] / truth[k] - 1 for k in ("stiffness", "damping", "mass")}
           for name, r in (("nominal", nominal), ("calibrated", calibrated))}
    for k in ("stiffness", "damping", "mass"):
        assert abs(err["calibrated"][k]) < 3 * calibrated[k + "_std"] / calibrated[k] + 0.005, (k, err)
    # the damping (the best-determined) shows the certificate's gain error, and its recovery
    assert err["nominal"]["damping"] == pytest.approx(gain - 1, abs=0.005), err
    # within 3 of its std (the fit's and the calibration's) and the agreement measured between
    # the world's squeeze-film damping and the analysis's over runs (-0.08 to -0.22 %)
    assert abs(err["calibrated"]["damping"]) < 3 * calibrated["damping_std"] / calibrated["damping"] + 0.0025, err
    assert abs(err["calibrated"]["mass"]) < abs(err["nominal"]["mass"]) - 0.02, err
    # the nominal error is the damping ratio's: a re-fit with zeta 0 or 0.2 moves m by tens of %
    path = tmp_path / "zeta.toml"
    moved = []
    for z in (0.0, 0.2):
        path.write_text(f"[force_sensor]\nresonance = {cal['resonance']}\ndamping_ratio = {z}\n")
        moved.append(harmonic.analyze_run(run, str(path))["mass"] / calibrated["mass"] - 1)
    assert moved[0] < -0.15 and moved[1] > 0.4 and math.isfinite(moved[0] + moved[1]), moved
