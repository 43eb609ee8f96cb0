"""Harmonic response on the simulated bench: k, b, m recovered from the transfer function."""
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from capillab.analysis.harmonic import fit_kbm, fit_sine


def cli(*args, timeout=300):
    p = subprocess.run([sys.executable, "-m", "capillab.daq.cli", *args], capture_output=True, text=True,
                       timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def test_fit_sine_recovers_amplitude_and_phase():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 2, 4000)
    y = 3.0 * np.sin(2 * np.pi * 5 * t + 0.4) + 0.5 + rng.normal(0, 0.01, len(t))
    r = fit_sine(t, y, 5.0)
    assert abs(r["amplitude"]) == pytest.approx(3.0, rel=1e-3)
    # y = Re(A e^{iwt}) with A = 3 e^{i(0.4 - pi/2)}
    assert np.angle(r["amplitude"]) == pytest.approx(0.4 - np.pi / 2, abs=1e-3)
    assert r["offset"] == pytest.approx(0.5, abs=1e-3) and r["std"] < 1e-3


def test_fit_kbm_on_exact_data():
    f = np.logspace(0, 3, 7)
    w = 2 * np.pi * f
    H = 10.0 - w * w * 5e-7 + 1j * w * 0.05
    r = fit_kbm(f, H, np.abs(H) * 1e-3)
    assert r["stiffness"] == pytest.approx(10.0, rel=1e-9)
    assert r["damping"] == pytest.approx(0.05, rel=1e-9)
    assert r["mass"] == pytest.approx(5e-7, rel=1e-9)


def test_harmonic_run_recovers_the_worlds_k_b_m(tmp_path):
    code, out, err = cli("run", "harmonic", "--sim", "--json", "--out", str(tmp_path))
    assert code == 0, err
    r = json.loads(out)
    code, out, err = cli("analyze", r["run_file"], "--json")
    assert code == 0, err
    a = json.loads(out)
    with h5py.File(r["run_file"], "r") as f:
        truth = json.loads(f.attrs["simulation_truth"])
    for key in ("stiffness", "damping", "mass"):
        assert a[key] == pytest.approx(truth[key], rel=0.05), key
        assert a["model_" + key] == pytest.approx(truth[key], rel=0.05), key
        assert a[key + "_std"] < 0.05 * abs(a[key])
    assert len(a["frequencies"]) == 7 and len(a["gain"]) == 7 and len(a["phase"]) == 7
    assert a["regimes"][0] == "k" and a["regimes"][-1] in ("b", "m")
    assert a["phase"][0] < 10 and a["phase"][-1] > 45      # from the k-regime to the b-regime
    # the camera's frames of the bridge (dry reference first), measured by the image pipeline
    assert a["image_valid_frames"] == a["image_frames"] == 7
    assert a["image_gap"] == pytest.approx(truth["gap"], rel=0.005)
    assert a["image_volume"] == pytest.approx(truth["volume"], rel=0.01)
    for key in ("top_left", "top_right", "bottom_left", "bottom_right"):
        assert a[f"image_contact_angle_{key}"] == pytest.approx(truth["camera_contact_angle"], abs=1.0)


def test_sweep_beyond_the_amplifier_is_refused_before_output(tmp_path):
    code, out, err = cli("run", "harmonic", "--sim", "--json", "--out", str(tmp_path), "--set", "stroke=10um",
                         "--set", "frequencies=1,100,1000")
    assert code == 1
    r = json.loads(out)
    assert "refused before any output" in r["reason"] and "f_max" in r["reason"]
    with h5py.File(r["run_file"], "r") as f:
        assert f["streams/force/value"].shape[0] == 0       # nothing was driven or recorded
