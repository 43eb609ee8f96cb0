"""Image mode ``slope`` (analysis/image/slope.py) on synthetic back-lit slopes (Lambert 2010,
sec. 6.8.2, fig. 6.40): angle, crest, toe and area against the drawn truth, the change between
two frames, and the refusals."""
import math

import numpy as np
import pytest

from capillab.analysis.image.slope import SlopeError, measure_slope, slope_change, synthetic_slope


@pytest.mark.parametrize("angle", [32.0, 38.0, 45.0, 55.0])
@pytest.mark.parametrize("face", ["right", "left"])
def test_angle_crest_toe_and_area_against_the_drawing(angle, face):
    crest_x = 90.0 if face == "right" else 230.0
    img = synthetic_slope(angle_deg=angle, face=face, crest_x=crest_x, crest_height=100.0, noise=0.01, seed=2)
    r = measure_slope(img, pixel_size=10e-6)
    run = 100.0 / math.tan(math.radians(angle))
    toe = crest_x + run if face == "right" else crest_x - run
    assert r["valid"] and r["face"] == face
    assert abs(r["angle"] - angle) < max(4 * r["angle_std"], 0.05)
    assert r["crest_x_px"] == pytest.approx(crest_x, abs=max(4 * r["crest_x_std_px"], 0.3))
    assert r["toe_x_px"] == pytest.approx(toe, abs=max(4 * r["toe_x_std_px"], 0.3))
    assert r["base_row_px"] == pytest.approx(170.0, abs=0.1) and r["height_px"] == pytest.approx(100.0, abs=0.3)
    plateau = crest_x if face == "right" else 320 - crest_x
    assert r["area_px2"] == pytest.approx(100.0 * plateau + 0.5 * 100.0 * run, rel=0.01)
    assert r["area"] == pytest.approx(r["area_px2"] * 1e-10) and r["units"]["area"] == "m^2"


def test_angle_std_covers_the_scatter_over_noise_seeds():
    angles, stds = [], []
    for seed in range(12):
        r = measure_slope(synthetic_slope(angle_deg=40.0, noise=0.06, blur=1.5, seed=seed))
        angles.append(r["angle"])
        stds.append(r["angle_std"])
    z = (np.array(angles) - 40.0) / np.array(stds)
    assert np.all(np.abs(z) < 4) and np.std(angles) < 3 * np.mean(stds)


def test_a_layer_that_falls_is_seen_and_noise_alone_is_not():
    before = synthetic_slope(angle_deg=45.0, crest_height=110.0, seed=1)
    after = synthetic_slope(angle_deg=45.0, crest_height=100.0, crest_x=90.0, seed=4)   # the top layer gone
    change = slope_change(before, after, pixel_size=1e-5)
    assert change["failed"] and change["fallen_area_px2"] > 500 and change["area_change_px2"] < 0
    assert change["fallen_area"] == pytest.approx(change["fallen_area_px2"] * 1e-10)
    assert change["crest_retreat_px"] == pytest.approx(10.0, abs=0.5)
    same = slope_change(before, synthetic_slope(angle_deg=45.0, crest_height=110.0, seed=9))
    assert not same["failed"] and abs(same["angle_change"]) < 4 * same["angle_change_std"]


def test_toe_out_of_frame_is_flagged_and_bad_frames_refused():
    r = measure_slope(synthetic_slope(angle_deg=22.0))
    assert not r["valid"] and any("toe" in f for f in r["flags"])
    with pytest.raises(SlopeError, match="contrast"):
        measure_slope(np.full((100, 100), 0.5))
    with pytest.raises(SlopeError, match="no heap"):
        measure_slope(synthetic_slope(crest_height=2.0))
    with pytest.raises(SlopeError):
        measure_slope(np.zeros((8, 8)))
    with pytest.raises(SlopeError, match="widths"):
        slope_change(synthetic_slope(), synthetic_slope(width=300))
