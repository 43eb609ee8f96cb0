"""Cameras: the simulated camera's frames and truth, a folder camera, and the camera
calibration protocol end to end."""
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from capillab.analysis.image import measure, synth
from capillab.analysis.image.io import write_image
from capillab.drivers.camera import FolderCamera, stream
from capillab.drivers.errors import ConnectionFailed, InstrumentTimeout
from capillab.simulators.camera_sim import SimulatedCamera


def test_simulated_camera_frames_carry_the_truth_and_measure_to_it():
    cam = SimulatedCamera(synth.Scene(theta_top=50, theta_bottom=70, tilt=1.0, blur=2.0, noise=0.02))
    cam.set_view("dry")
    ref = cam.grab().image
    cam.set_view("wet")
    frames = list(stream(cam, rate=200.0, count=3))
    assert [f.index for f in frames] == [1, 2, 3]
    assert frames[1].timestamp > frames[0].timestamp
    truth = frames[0].meta["truth"]
    assert frames[0].image.shape == (768, 1024)
    assert not np.array_equal(frames[0].image, frames[1].image)      # fresh noise per frame
    m = measure.measure(frames[0].image, ref, pixel_size=truth["pixel_size"])
    assert m["valid"]
    assert m["gap"] == pytest.approx(truth["gap"], rel=0.003)
    assert m["volume"] == pytest.approx(truth["volume"], rel=0.01)
    assert m["contact_angle_top_left"] == pytest.approx(truth["contact_angle_top"], abs=1.0)
    assert m["contact_angle_bottom_right"] == pytest.approx(truth["contact_angle_bottom"], abs=1.0)


def test_folder_camera(tmp_path):
    for i in range(3):
        write_image(tmp_path / f"f{i}.png", np.full((20, 30), 10.0 * (i + 1)))
    cam = FolderCamera(str(tmp_path), pixel_size=2e-6)
    values = [cam.grab().image.mean() for _ in range(3)]
    assert values == pytest.approx([2000.0, 4000.0, 6000.0])
    with pytest.raises(InstrumentTimeout):
        cam.grab()
    with pytest.raises(ConnectionFailed):
        FolderCamera(str(tmp_path / "none"))


def test_calibrate_camera_on_the_simulated_bench(tmp_path):
    p = subprocess.run([sys.executable, "-m", "capillab.daq.cli", "run", "calibrate-camera", "--sim", "--json",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    with h5py.File(r["run_file"], "r") as f:
        truth = json.loads(f.attrs["simulation_truth"])
        assert f["images/camera/frames"].shape == (5, 768, 1024)
        assert f["images/camera/time"].shape == (5,)
    a = r["analysis"]
    assert a["pixel_size"] == pytest.approx(truth["pixel_size"], rel=0.002)
    assert "[camera]" in open(a["calibration_file"]).read()
