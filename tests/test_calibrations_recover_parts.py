"""Issue 13: each calibration recovers its part's true value (drawn per seed by
simulators/physics_parts.py) within 3 of its stated standard deviations, over three seeds, and a
run that skips it shows the error that the calibration file removes.

- calibrate-camera: the pixel size (1 % spread) from the 1 mm slip gauge;
- calibrate-shuttle: the shuttle's stiffness (3 %) by its free resonance with the weighed mass,
  and the shuttle laser's (LC-2440) analog scale (1 %) from the known force against it;
- calibrate-displacement-sensor: the shift laser's scale (1 %) against the M-126's encoder.

The FT-S270's sensitivity (static proof masses) is in tests/test_force_sensor_calibration.py,
beside its resonance and damping ratio. The runs are the seeds table's (benchmarks/scores.py
LIGHT: ring and force records of 1 s, four stage steps), made once per session and shared with
tests/test_scores_table.py."""
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from shared_runs import scores_module, shared_run

from capillab.daq.session import RunRequest, run_session

scores = scores_module()
#: the seeds table's short runs (benchmarks/scores.py LIGHT), shared with it (tests/shared_runs.py)
SEEDS = [1, 2, 3]


def _truth(run_file) -> dict:
    with h5py.File(run_file, "r") as f:
        return json.loads(f.attrs["simulation_truth"])


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """calibrated(protocol, seed) -> (analysis, truth) of the shared short run."""
    def get(protocol, seed):
        run = shared_run(tmp_path_factory, protocol, seed, dict(scores.LIGHT.get(protocol, {})))
        assert run.status == "completed" and run.analysis_error is None, (run.reason, run.analysis_error)
        truth = _truth(run.run_file)
        assert truth["seed"] == seed
        return run.analysis, truth
    return get


def _within(fitted, std, true, sigmas=3.0):
    return abs(fitted - true) <= sigmas * std, (fitted, std, true, (fitted - true) / std if std else math.inf)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_camera_calibration_recovers_the_drawn_pixel_size(seed, calibrated):
    """Agreement measured between the camera's drawn pixel size and the slip-gauge fit
    (analysis.image.measure.calibrate_gauge) over three frames: 3 stated sd (measured with the
    image branch's gauge fit: 0.4-1.0 sd, about 2e-6 relative; before it, the frames' scatter as
    the sd left out a +3.8e-5 bias: 5-31 sd)."""
    a, truth = calibrated("calibrate-camera", seed)
    true = truth["parts"]["pixel_size"]["true"]
    ok, figures = _within(a["pixel_size"], a["pixel_size_std"], true)
    assert ok, figures
    assert abs(true / 2e-6 - 1) > 10 * a["pixel_size_std"] / a["pixel_size"]   # the nominal would be off


@pytest.mark.slow
def test_camera_calibration_file_recovers_gap_and_volume(calibrated):
    """Downstream (seed 5, pixel size +1.7 % off the nominal 2 um): a wet frame of the same camera
    measured with the lens's nominal scale is off by the scale error in gap (x1) and volume (x3);
    with the calibration file (read as ``capillab image measure --calibration`` reads it) both
    come back. Measured: nominal gap -1.65 %, volume -4.9 %; calibrated +3.5e-5 / +1.6e-4."""
    import argparse

    from capillab.analysis.image import measure
    from capillab.daq.image_cli import _pixel_size
    from capillab.simulators.camera_sim import SimulatedCamera

    a, truth = calibrated("calibrate-camera", 5)
    cam = SimulatedCamera(pixel_size=truth["parts"]["pixel_size"]["true"])
    cam.set_view("dry")
    ref = cam.grab()
    cam.set_view("wet")
    frame = cam.grab()
    true = frame.meta["truth"]
    calibrated_size, calibrated_std = _pixel_size(argparse.Namespace(scale=None, calibration=a["calibration_file"]))
    assert calibrated_size == pytest.approx(a["pixel_size"]) and calibrated_std == pytest.approx(a["pixel_size_std"])
    err = {}
    for name, size in (("nominal", 2e-6), ("calibrated", calibrated_size)):
        r = measure.measure(frame.image, ref.image, pixel_size=size)
        assert r["valid"], r
        err[name] = (r["gap"] / true["gap"] - 1, r["volume"] / true["volume"] - 1)
    scale = 2e-6 / truth["parts"]["pixel_size"]["true"] - 1
    assert err["nominal"][0] == pytest.approx(scale, abs=5e-4), err
    assert err["nominal"][1] == pytest.approx((1 + scale) ** 3 - 1, abs=2e-3), err
    assert abs(err["calibrated"][0]) < 5e-4 and abs(err["calibrated"][1]) < 2e-3, err
    assert abs(err["calibrated"][1]) < abs(err["nominal"][1]) / 5, err


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_shuttle_calibration_recovers_stiffness_and_laser_scale(seed, calibrated):
    """Agreement measured between the world's drawn shuttle stiffness and the ring-down fit's
    m (omega^2 + 1/tau^2) (Lambert 2010 sec. 5.3.1), and between the shuttle laser's drawn scale
    and the known force's displacement against F / k_res: 3 stated sd each (the fits'
    covariances; the shuttle mass and the proof mass exact)."""
    a, truth = calibrated("calibrate-shuttle", seed)
    parts = truth["parts"]
    ok, figures = _within(a["stiffness"], a["stiffness_std"], parts["shuttle_stiffness"]["true"])
    assert ok, figures
    ok, figures = _within(a["sensor_scale"], a["sensor_scale_std"], parts["shuttle_sensor_scale"]["true"])
    assert ok, figures
    # the resonance method alone is informative against the 3 % spread; the combined std also
    # covers the known-force method's disagreement (issue 25), so it bounds their difference
    assert a["stiffness_resonance_std"] < 1e-3 * a["stiffness"]
    assert a["stiffness_std"] >= abs(a["methods_difference"]) / 2
    assert abs(parts["shuttle_stiffness"]["true"] - 1.0) > 3 * a["stiffness_resonance_std"]
    text = Path(a["calibration_file"]).read_text()
    assert "[shuttle]" in text and "[displacement_sensor]" in text and "stiffness_std" in text


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_displacement_sensor_calibration_recovers_the_shift_laser_scale(seed, calibrated):
    """Agreement measured between the shift laser's drawn scale and its reading against the
    C-863/M-126 encoder over four one-direction steps: 3 stated sd (fit plus the encoder's
    200 nm resolution)."""
    a, truth = calibrated("calibrate-displacement-sensor", seed)
    true = truth["parts"]["shift_sensor_scale"]["true"]
    ok, figures = _within(a["scale"], a["scale_std"], true)
    assert ok, figures
    assert a["scale_std"] < 2e-3 * a["scale"]
    assert abs(true / a["scale_driver"] - 1) > 3 * a["scale_std"] / a["scale"] or abs(true / 3e-4 - 1) < 2e-3


@pytest.mark.slow
def test_lateral_static_with_the_calibration_files(calibrated, tmp_path):
    """Downstream (seed 5: k_sh -4.4 %, shuttle laser -2.5 %, shift laser +1.3 % off their
    nominal values): one short lateral-static run analysed three ways: as the bench file says
    (nominal k_sh and scales), with the calibration files (calibrate-shuttle for k_sh and the
    shuttle laser, calibrate-displacement-sensor for the shift laser), and with the world's true
    values. The calibrated analysis equals the true-value one within the calibrations'
    uncertainty (measured +0.09 % against a propagated 0.18 %); the nominal one is off by the
    parts' errors (measured +1.8 %). The run's settle (0.3 s) is far too
    short for the static method itself (against the world's k_c it leaves a settling bias of
    +12 % after 0.3 s, -3.7 % after 1 s, -0.6 % after 1.5 s, -0.3 % after 4 s; tests/test_lateral_e2e.py checks the
    method with the full settle): the comparison is between analyses of the same record."""
    from capillab.analysis import lateral_fit
    from capillab.analysis.runfile import read_run

    shuttle, _ = calibrated("calibrate-shuttle", 5)
    shift, _ = calibrated("calibrate-displacement-sensor", 5)
    out = run_session(RunRequest("lateral-static", sim=True, seed=5, out_dir=str(tmp_path),
                                 overrides={"shifts": "0um:60um:3", "settle": 0.3, "record_time": 0.1}))
    assert out.status == "completed" and out.analysis_error is None, out.reason
    truth = _truth(out.run_file)
    p = truth["parts"]
    perfect = {}
    for name, text in (("shuttle", f"[shuttle]\nstiffness = {p['shuttle_stiffness']['true']!r}\n"),
                       ("x", f"[displacement_sensor]\nscale = {p['shuttle_sensor_scale']['true']!r}\n"),
                       ("e", f"[displacement_sensor]\nscale = {p['shift_sensor_scale']['true']!r}\n")):
        perfect[name] = tmp_path / f"true-{name}.toml"
        perfect[name].write_text(text)
    run = read_run(out.run_file)
    nominal = lateral_fit.analyze_static(run)["lateral_stiffness"]
    cal = lateral_fit.analyze_static(run, shuttle=shuttle["calibration_file"],
                                     shuttle_sensor=shuttle["calibration_file"],
                                     shift_sensor=shift["calibration_file"])
    true = lateral_fit.analyze_static(run, shuttle=str(perfect["shuttle"]), shuttle_sensor=str(perfect["x"]),
                                      shift_sensor=str(perfect["e"]))["lateral_stiffness"]
    assert cal["shuttle_stiffness"] == pytest.approx(shuttle["stiffness"])
    # the calibrations' own uncertainty, propagated roughly (k_sh and the two scales, in quadrature)
    rel = float(np.sqrt((shuttle["stiffness_std"] / shuttle["stiffness"]) ** 2
                        + 4 * (shuttle["sensor_scale_std"] / shuttle["sensor_scale"]) ** 2
                        + 4 * (shift["scale_std"] / shift["scale"]) ** 2))
    err_cal, err_nom = cal["lateral_stiffness"] / true - 1, nominal / true - 1
    assert abs(err_cal) <= 3 * rel + 1e-6, (err_cal, rel)
    # the nominal parts are off by much more than the calibrated result: on this seed 1.9 %
    # against 0.44 % (the calibrated budget, 1.4 %, now covers the shuttle methods' difference)
    assert abs(err_nom) > 3 * abs(err_cal), (err_nom, err_cal, rel)


class _AI:
    channels = ("x",)

    def read(self):
        return np.array([2.0])

    def identity(self):
        return {"instrument": "ai"}


def test_lc2440_driver_takes_the_calibration_file(tmp_path):
    """The [displacement_sensor] scale of a calibration file replaces the bench file's."""
    from capillab.daq.instruments import _load_calibration
    from capillab.drivers.analog_sensors import SPEC_LC2440

    def build(text=None):
        extra = {}
        if text is not None:
            path = tmp_path / "cal.toml"
            path.write_text(text)
            extra["calibration_file"] = str(path)
        cfg = SPEC_LC2440.config(driver="lc-2440", input="daq", scale="0.3 mm/V", **extra)
        return SPEC_LC2440.build(cfg, "shift_sensor", {"input": _AI()}, {"load_calibration": _load_calibration})

    plain = build()
    assert plain.read() == pytest.approx(0.6e-3) and plain.identity()["calibration"] == "bench config"
    cal = build("[displacement_sensor]\nscale = 3.03e-4\nscale_std = 2e-8\n")
    assert cal.read() == pytest.approx(2 * 3.03e-4)
    ident = cal.identity()
    assert ident["scale"] == 3.03e-4 and ident["scale_std"] == 2e-8
    assert ident["calibration"].startswith("calibration file")
    with pytest.raises(ValueError, match=r"no \[displacement_sensor\] scale"):
        build("[shuttle]\nstiffness = 1.0\n")
    with pytest.raises(ValueError, match=r"no \[displacement_sensor\] scale"):
        build("[displacement_sensor]\nscale = -1.0\n")


def test_settings_are_checked():
    """The protocols' own checks of their settings (``check_settings``, made before any bench
    starts): one line each naming ``settings.<key>``."""
    from capillab.daq.settings import resolve_settings
    from capillab.protocols import load

    def problems(name, **over):
        cls = load(name)
        base = {"origin": 0.01} if "origin" in cls.SETTINGS else {}
        return cls.check_settings(resolve_settings(cls.SETTINGS, base, over))

    assert problems("calibrate-displacement-sensor", steps="100um:0um:3") == [
        "settings.steps: must increase (one direction keeps the backlash constant), got '100um:0um:3'"]
    assert problems("calibrate-displacement-sensor", steps="0um:50um:2")[0].startswith(
        "settings.steps: at least three steps")
    assert problems("calibrate-force-sensor", masses="20mg") == ["settings.masses: at least two masses, got '20mg'"]
    assert problems("calibrate-displacement-sensor") == problems("calibrate-force-sensor") == []
    cls = load("calibrate-force-sensor")
    assert cls(resolve_settings(cls.SETTINGS)).masses == pytest.approx([0, 10e-6, 20e-6, 50e-6, 100e-6, 0])


def test_hung_masses_and_their_tolerance():
    """The world's static load is the hung mass's weight from the moment it is hung; the
    tolerance is class E2's MPE (OIML R 111-1:2004 Table 1, as tabulated by KERN,
    en.kern-lab.com/dakksdkd/weights/oiml: 20 mg +-0.010 mg, 50 mg +-0.012 mg)."""
    from capillab.protocols.calibrate_force_sensor import mass_tolerance
    from capillab.simulators.sensor_world import ForceProbeWorld

    clock = type("C", (), {"t": 0.0, "__call__": lambda self: self.t})()
    world = ForceProbeWorld(clock=clock)
    clock.t = 1.0
    world.hang_mass(20e-6)
    clock.t = 2.0
    world.hang_mass(50e-6)
    world.pluck(1e-4, 0.5)
    f = world.force(np.array([0.5, 1.5, 2.2, 3.0]))
    assert f == pytest.approx([0.0, 9.81 * 20e-6, 9.81 * 50e-6 + 1e-4, 9.81 * 50e-6])
    assert mass_tolerance(0.0) == 0.0 and mass_tolerance(20e-6) == pytest.approx(0.010e-6)
    assert mass_tolerance(30e-6) == pytest.approx(0.012e-6)      # the next listed weight's
