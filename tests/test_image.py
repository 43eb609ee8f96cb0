"""The image pipeline on synthetic back-lit images with known truth (exact Young-Laplace
profiles, blur, noise, uneven light, tilt), and the image CLI."""
import json
import math

import numpy as np
import pytest
from clirun import run_cli as cli

from capillab.analysis.image import measure
from capillab.analysis.image.io import write_image
from capillab.simulators import render as synth

# (theta_top, theta_bottom, tilt, blur, noise, gap, bottom radius)
BRIDGES = [
    (20, 20, 0.5, 2.0, 0.02, 200, 300),
    (30, 45, -1.0, 1.5, 0.01, 180, 260),
    (60, 60, 2.0, 2.0, 0.02, 300, 180),
    (50, 70, 1.5, 2.0, 0.02, 300, 180),
    (90, 90, -2.0, 1.0, 0.02, 300, 180),
    (120, 120, -2.0, 2.0, 0.02, 300, 180),
    (150, 150, 1.0, 2.0, 0.02, 250, 180),
    (160, 160, 2.0, 2.0, 0.02, 250, 180),
]


@pytest.mark.parametrize("tt, tb, tilt, blur, noise, gap, radius", BRIDGES)
def test_bridge_with_dry_reference(tt, tb, tilt, blur, noise, gap, radius):
    sc = synth.Scene(theta_top=tt, theta_bottom=tb, tilt=tilt, blur=blur, noise=noise, gap=gap, radius=radius)
    img, truth = synth.render(sc)
    ref, _ = synth.render(sc, wet=False, rng=np.random.default_rng(99))
    m = measure.measure(img, ref)
    assert m["valid"], m["flags"]
    for face in ("top", "bottom"):
        for side in ("left", "right"):
            assert m[f"contact_angle_{face}_{side}"] == pytest.approx(truth[f"theta_{face}"], abs=1.0)
            assert 0 < m[f"contact_angle_{face}_{side}_std"] < 1.0
    assert m["gap"] == pytest.approx(truth["gap"], abs=0.5)
    assert m["volume"] == pytest.approx(truth["volume"], rel=0.01)
    assert m["volume_left"] == pytest.approx(truth["volume"], rel=0.01)
    assert m["volume_right"] == pytest.approx(truth["volume"], rel=0.01)
    assert m["tilt"] == pytest.approx(tilt, abs=0.05)


def test_bridge_without_reference_on_even_light():
    sc = synth.Scene(theta_top=70, theta_bottom=70, blur=1.5, noise=0.01, lighting=0.05)
    img, truth = synth.render(sc)
    m = measure.measure(img)
    assert m["valid"], m["flags"]
    assert m["contact_angle_bottom_left"] == pytest.approx(70, abs=1.5)
    assert m["gap"] == pytest.approx(truth["gap"], abs=1.0)
    assert m["volume"] == pytest.approx(truth["volume"], rel=0.02)


@pytest.mark.parametrize("theta, radius", [(30, 200), (70, 200), (110, 200), (150, 100)])
def test_sessile_drop(theta, radius):
    img, truth = synth.render_sessile(theta=theta, tilt=1.0, blur=2, noise=0.02, base_radius=radius)
    ref, _ = synth.render_sessile(theta=theta, tilt=1.0, blur=2, noise=0.02, wet=False, seed=5, base_radius=radius)
    m = measure.measure(img, ref, mode="sessile")
    assert m["valid"], m["flags"]
    assert m["contact_angle_left"] == pytest.approx(theta, abs=0.5)
    assert m["contact_angle_right"] == pytest.approx(theta, abs=0.5)
    assert m["base_width"] == pytest.approx(truth["base_width"], abs=2.0)
    assert m["height"] == pytest.approx(truth["height"], abs=1.0)
    assert m["volume"] == pytest.approx(truth["volume"], rel=0.01)


def test_slip_gauge_pixel_size_within_0_2_percent():
    img, truth = synth.render_gauge(thickness=500.0, tilt=1.0, blur=2.0, noise=0.02)
    r = measure.calibrate_gauge(img, 1e-3)
    assert r["pixel_size"] == pytest.approx(1e-3 / 500.0, rel=0.002)
    assert r["pixel_size_std"] < 0.001 * r["pixel_size"]


def test_no_meniscus_and_truncated_and_blank_are_invalid_with_a_reason():
    sc = synth.Scene()
    dry, _ = synth.render(sc, wet=False)
    r = measure.measure(dry, dry)
    assert r["valid"] is False and "no meniscus" in r["reason"]
    blank = np.full((768, 1024), 120.0)
    r = measure.measure(blank)
    assert r["valid"] is False and "no solid face" in r["reason"]
    # a bridge cut by the frame: shifted so its right side leaves the image
    wide = synth.Scene(theta_top=150, theta_bottom=150, gap=250, radius=180, center=(900, 384))
    img, _ = synth.render(wide)
    ref, _ = synth.render(wide, wet=False)
    r = measure.measure(img, ref)
    assert r["valid"] is False and any("frame" in f or "truncated" in f or "too few" in f for f in r["flags"])


def test_reference_of_another_size_is_an_error():
    with pytest.raises(ValueError, match="reference"):
        measure.measure(np.zeros((10, 10)), np.zeros((12, 10)))


def test_image_cli_measure_calibrate_and_folders(tmp_path):
    sc = synth.Scene(theta_top=50, theta_bottom=70, tilt=1.5, blur=2, noise=0.02)
    img, truth = synth.render(sc)
    ref, _ = synth.render(sc, wet=False, rng=np.random.default_rng(3))
    frames = tmp_path / "frames"
    frames.mkdir()
    write_image(frames / "a.png", img)
    write_image(frames / "b.png", img)
    write_image(tmp_path / "ref.png", ref)
    gauge, _ = synth.render_gauge(thickness=500.0)
    write_image(tmp_path / "gauge.png", gauge)
    code, out, err = cli("image", "calibrate", str(tmp_path / "gauge.png"), "--gauge", "1mm", "--json",
                         "--save", str(tmp_path / "cam.toml"))
    assert code == 0, err
    assert json.loads(out)["pixel_size"] == pytest.approx(2e-6, rel=0.002)
    code, out, err = cli("image", "measure", str(frames), "--reference", str(tmp_path / "ref.png"),
                         "--calibration", str(tmp_path / "cam.toml"), "--json")
    assert code == 0, err
    rows = json.loads(out)
    assert len(rows) == 2
    for r in rows:
        assert r["valid"] and r["units"]["gap"] == "m" and r["units"]["contact_angle_top_left"] == "deg"
        assert r["gap"] == pytest.approx(truth["gap"] * 2e-6, rel=0.005)
        assert r["volume"] == pytest.approx(truth["volume"] * 8e-18, rel=0.015)
        assert r["contact_angle_top_left"] == pytest.approx(50, abs=1.0)
    code, out, err = cli("image", "measure", str(tmp_path / "missing.png"))
    assert code == 2 and "no such file" in err and "Traceback" not in err
    (tmp_path / "junk.png").write_text("not an image")
    code, out, err = cli("image", "measure", str(tmp_path / "junk.png"))
    assert code == 2 and "not a readable image" in err
    code, out, err = cli("image", "measure", str(frames / "a.png"), "--scale", "fast")
    assert code == 2 and "--scale" in err


@pytest.mark.parametrize("theta, radius", [(40, 180), (120, 180)])
def test_sessile_drop_on_a_mirror_finds_the_baseline_from_the_reflection(theta, radius):
    img, truth = synth.render_sessile(theta=theta, tilt=0.5, blur=2, noise=0.02, base_radius=radius, reflection=0.97)
    ref, _ = synth.render_sessile(theta=theta, tilt=0.5, blur=2, noise=0.02, wet=False, seed=5, base_radius=radius,
                                  reflection=0.97)
    m = measure.measure(img, ref, mode="sessile")
    assert m["valid"] and "baseline from the drop's reflection" in m["flags"]
    # the mirror line is found to a fraction of a degree: the angles hold within 0.75 deg
    assert m["contact_angle_left"] == pytest.approx(theta, abs=0.75)
    assert m["contact_angle_right"] == pytest.approx(theta, abs=0.75)
    assert m["volume"] == pytest.approx(truth["volume"], rel=0.01)


def test_video_files_give_one_result_per_frame(tmp_path):
    import cv2

    sc = synth.Scene(theta_top=80, theta_bottom=80, blur=1.5, noise=0.01)
    img, truth = synth.render(sc)
    ref, _ = synth.render(sc, wet=False, rng=np.random.default_rng(4))
    write_image(tmp_path / "ref.png", ref)
    path = tmp_path / "run.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (1024, 768), isColor=False)
    assert writer.isOpened()
    for _ in range(3):
        writer.write(np.clip(img, 0, 255).astype(np.uint8))
    writer.release()
    ref8 = tmp_path / "ref8.png"
    cv2.imwrite(str(ref8), np.clip(ref, 0, 255).astype(np.uint8))
    code, out, err = cli("image", "measure", str(path), "--reference", str(ref8), "--json")
    assert code == 0, err
    rows = json.loads(out)
    assert [r["image"] for r in rows] == [f"{path}#{i}" for i in range(3)]
    for r in rows:
        assert r["valid"], r["flags"]
        assert r["gap"] == pytest.approx(truth["gap"], abs=1.0)          # 8-bit, JPEG-compressed frames
        assert r["contact_angle_bottom_left"] == pytest.approx(80, abs=2.0)


def test_invalid_result_exits_1_with_a_readable_flag_and_sizes_are_capped(tmp_path):
    import numpy as np

    from capillab.analysis.image.io import write_image

    blank = tmp_path / "blank.png"
    write_image(blank, np.full((120, 160), 1.0))
    code, out, err = cli("image", "measure", str(blank), "--scale", "2um")
    assert code == 1
    assert "invalid (" in out and "array(" not in out and "\n" not in out.strip()
    tiny = tmp_path / "tiny.png"
    write_image(tiny, np.full((4, 4), 1.0))
    code, out, err = cli("image", "measure", str(tiny), "--scale", "2um")
    assert code == 2 and "too small" in err


def test_a_calibration_files_pixel_size_std_reaches_the_lengths(tmp_path):
    """`image measure --calibration` propagates the file's pixel_size_std: a length's relative
    std gains that of the pixel size, a volume's three times it (GUM 5.1.2); --scale has none.
    It was ignored: the same stds with a pixel size known to 1e-4 or to 5e-3."""
    sc = synth.Scene(theta_top=50, theta_bottom=70, blur=2, noise=0.02)
    img, _truth = synth.render(sc)
    ref, _ = synth.render(sc, wet=False, rng=np.random.default_rng(3))
    write_image(tmp_path / "a.png", img)
    write_image(tmp_path / "ref.png", ref)
    got = {}
    for name, rel in (("tight", 1e-9), ("loose", 5e-3)):
        (tmp_path / f"{name}.toml").write_text(f"[camera]\npixel_size = 2e-6\npixel_size_std = {2e-6 * rel}\n")
        code, out, err = cli("image", "measure", str(tmp_path / "a.png"), "--reference", str(tmp_path / "ref.png"),
                             "--calibration", str(tmp_path / f"{name}.toml"), "--json")
        assert code == 0, err
        got[name] = json.loads(out)
    tight, loose = got["tight"], got["loose"]
    assert loose["gap_std"] == pytest.approx(math.hypot(tight["gap_std"], 5e-3 * loose["gap"]), rel=1e-6)
    assert loose["volume_std"] == pytest.approx(math.hypot(tight["volume_std"], 3 * 5e-3 * loose["volume"]), rel=1e-6)
    assert loose["contact_angle_top_left_std"] == tight["contact_angle_top_left_std"]     # angles: no scale
    assert loose["pixel_size_std"] == pytest.approx(1e-8)
