"""Pull-off end to end on the simulated bench, through the CLI, compared with the world."""
import json
import math
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from clirun import run_cli as cli

# The commands run in this process (tests/clirun.py); the Ctrl-C test starts a real child, the
# signal and the process being its point.

CYCLES = 10


@pytest.fixture(scope="module")
def run_file(pull_off_ten_cycles):
    """The ten-cycle run with the camera that tests/conftest.py makes once for the session
    (quick moves; the default settings run in test_set_overrides_with_units)."""
    analysis, *_, path = pull_off_ten_cycles
    assert analysis["status"] == "completed"
    return path


def test_pull_off_force_matches_model_and_world(run_file):
    """Two methods and one imperfect part. The world's meniscus law (simulators.physics_axial,
    z-integration from the plane) against the analysis model (analysis.nonpinned, arc-length
    double shooting): they agree to 1e-8 at contact and 0.15 % at rupture (measured), so 0.1 %
    and 0.5 % here. The run used the beam's NOMINAL stiffness while the world's beam is drawn
    off it (seeded parts), so the uncalibrated force is off by k_nominal / k_true; corrected, it
    matches the world's per-cycle truth within 1 % (acquisition, beam dynamics, evaporation
    during the retract)."""
    code, stdout, stderr = cli("analyze", run_file, "--json")
    assert code == 0, stderr
    a = json.loads(stdout)
    assert len(a["pull_off_force"]) == CYCLES
    with h5py.File(run_file, "r") as f:
        truth = json.loads(f.attrs["simulation_truth"])
    assert "z" in truth["method"] and truth["seed"] is not None
    beam = truth["parts"]["beam_stiffness"]
    ratio = beam["nominal"] / beam["true"]
    assert abs(ratio - 1) < 0.1
    assert truth["pull_off_force"] == pytest.approx(a["model_pull_off_force"], rel=1e-3)
    assert truth["rupture_gap"] == pytest.approx(a["model_rupture_distance"], rel=5e-3)
    cycles = truth["cycles"]
    assert len(cycles) == CYCLES
    for f, d, c in zip(a["pull_off_force"], a["rupture_distance"], cycles):
        assert f == pytest.approx(ratio * c["pull_off_force"], rel=0.01)      # the calibration error shows
        assert f / ratio == pytest.approx(c["pull_off_force"], rel=0.01)      # and corrects
        assert d == pytest.approx(c["rupture_gap"], rel=0.02)
    # water evaporates over the run: less liquid every cycle, and the rupture gap shrinks with it
    vols = [c["volume_at_rupture"] for c in cycles]
    assert vols[0] < truth["volume"] and all(b < a for a, b in zip(vols, vols[1:]))
    assert cycles[-1]["rupture_gap"] < cycles[0]["rupture_gap"]
    assert a["units"]["pull_off_force"] == "N" and a["units"]["rupture_distance"] == "m"


def test_run_file_is_complete_and_self_describing(run_file):
    with h5py.File(run_file, "r") as f:
        assert f.attrs["status"] == "completed"
        assert f.attrs["protocol"] == "pull-off"
        for name, grp in f["streams"].items():
            assert grp.attrs["units"], name
            assert grp["value"].attrs["units"] and grp["time"].attrs["units"] == "s"
            assert grp["value"].shape[0] > 1000
        kinds = [k.decode() for k in f["events"]["kind"]]
        assert kinds.count("contact") == CYCLES and kinds.count("rupture") == CYCLES
        ids = json.loads(f.attrs["instruments"])
        assert "C-863" in ids["stage"]["idn"] and ids["force"]["stiffness"] == 5.0
        assert "bench_config" in f.attrs and "[instruments.stage]" in f.attrs["bench_config"]
        assert json.loads(f.attrs["settings"])["cycles"] == CYCLES
        assert "json" in f["results"].attrs


def test_info_and_runs(run_file):
    code, out, _ = cli("info", run_file)
    assert code == 0 and "completed" in out and "force" in out
    code, out, _ = cli("runs", str(__import__("pathlib").Path(run_file).parent), "--json")
    rows = json.loads(out)
    assert rows[0]["status"] == "completed" and rows[0]["duration"] > 5


def test_sigint_aborts_cleanly(tmp_path):
    # the signal comes on the wall clock: the simulated bench keeps a pace (three times real time)
    proc = subprocess.Popen([sys.executable, "-m", "capillab.daq.cli", "run", "pull-off", "--sim", "--speed", "3",
                             "--json", "--out", str(tmp_path), "--no-analyze"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60

    def recording():                       # the live file holds a flushed force sample
        files = list(tmp_path.glob("*.h5"))
        try:
            with h5py.File(files[0], "r", swmr=True) as f:
                return f["streams/force/value"].shape[0] > 0
        except (IndexError, OSError, KeyError):
            return False

    while not recording():
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    result = json.loads(out)
    assert result["status"] == "aborted"
    with h5py.File(result["run_file"], "r") as f:
        assert f.attrs["status"] == "aborted"
        assert "SIGINT" in f.attrs["reason"]
        assert f["streams/force/value"].shape[0] > 0
        assert b"abort" in list(f["events"]["kind"])


def test_set_overrides_with_units(tmp_path):
    code, out, err = cli("run", "pull-off", "--sim", "--json", "--out", str(tmp_path), "--set", "cycles=1",
                         "--set", "retract_speed=150um/s", "--set", "dwell=0.2s")
    assert code == 0, err
    r = json.loads(out)
    with h5py.File(r["run_file"], "r") as f:
        s = json.loads(f.attrs["settings"])
    assert s["cycles"] == 1 and s["retract_speed"] == pytest.approx(150e-6) and s["dwell"] == 0.2
    assert len(r["analysis"]["pull_off_force"]) == 1


def test_force_interlock_fails_the_run_and_keeps_the_data(tmp_path):
    code, out, err = cli("run", "pull-off", "--sim", "--json", "--out", str(tmp_path), "--set", "cycles=1",
                         "--set", "force_limit=100uN")
    assert code == 1
    r = json.loads(out)
    assert r["status"] == "failed" and "interlock" in r["reason"]
    with h5py.File(r["run_file"], "r") as f:
        assert f.attrs["status"] == "failed"
        assert f["streams/force/value"].shape[0] > 0
        assert b"interlock" in list(f["events"]["kind"])


# --- the side camera over ten cycles (issue 13 items 3-4): the liquid as it behaves (water
# evaporating, the bridge splitting at each rupture and joining again at the next jump-in),
# filmed a few times per cycle, measured on the frames, and the meniscus model per cycle from
# those measured inputs against the measured force; the same run as above

def _stalled(run_file, cycles, gap=0.02):
    """Cycles whose sampling paused for more than ``gap`` s between the retract's start and
    just past the peak: a loaded machine stalls the in-process simulators, the stage moves on
    unsampled and the peak (a sharp corner at solid separation) is missed."""
    from capillab.analysis.runfile import read_run

    run = read_run(run_file)
    t, f = run.streams["force"].time, run.streams["force"].value
    out = []
    for c in range(cycles):
        ev = {e.kind: e.time for e in run.events if e.cycle == c}
        i = np.flatnonzero((t >= ev["retract"]) & (t <= ev.get("rupture", ev["retracted"])))
        j = i[np.argmin(f[i])]
        k = i[i <= j + 3]
        if len(k) > 1 and np.diff(t[k]).max() > gap:
            out.append(c)
    return out


def _check(a, truth, cycles):
    """The per-cycle comparison; returns (measured - model) / model_std per cycle."""
    beam = truth["parts"]["beam_stiffness"]
    ratio = beam["nominal"] / beam["true"]          # the run used the beam's nominal stiffness
    assert a["model_inputs"] == "camera" and a["inputs"] == ["camera"] * cycles
    assert a["image_valid_frames"] == [3] * cycles
    f = np.array(a["pull_off_force"]) / ratio       # corrected, as calibrate-beam would
    m, s = np.array(a["model_pull_off_force_per_cycle"]), np.array(a["model_pull_off_force_per_cycle_std"])
    world = [c["volume_at_retract"] for c in truth["cycles"]]
    px = truth["parts"]["pixel_size"]
    scale = (px["nominal"] / px["true"]) ** 3       # the frames carry the lens's nominal scale
    assert np.array(a["volume"]) == pytest.approx(scale * np.array(world), rel=0.015)
    # the pixel size's 1 % tolerance enters the volume three times (issue 25)
    assert np.all(np.array(a["volume_std"]) < 0.035 * np.array(a["volume"]))
    for k in ("receding_angle_top", "receding_angle_bottom"):
        assert a[k] == pytest.approx([30.0] * cycles, abs=1.0)
    assert a["advancing_angle_top"] == pytest.approx([42.0] * cycles, abs=1.0)
    # the model's std: the camera's inputs (volume, receding angles) below 1 %, and the sample's
    # nominal gripper radius and surface tension (2 % and 1 %, assumed tolerances; common to
    # every cycle) beside them: below 4 % in all
    camera = np.array([math.sqrt(sum(c["contribution"] ** 2 for c in b if c["source"] == "camera frames"))
                       for b in a["model_pull_off_force_per_cycle_budget"]])
    assert np.all((camera > 0) & (camera < 0.01 * m))
    assert np.all((s > camera) & (s < 0.04 * m))
    # the chain camera -> image measurement -> model against the world's own force for the
    # liquid it held at each retract (physics_axial; independent of the acquisition)
    own = np.array([c["pull_off_force"] for c in truth["cycles"]])
    assert np.all(np.abs(own - m) < 2 * s), (own - m) / s
    return (f - m) / s, f, m


@pytest.mark.slow
def test_ten_cycles_volume_loss_and_the_model_tracks_the_force(pull_off_ten_cycles):
    """The issue's done-when. Ten cycles: the water evaporates (the world's Maxwell rate; the
    rupture splits the bridge into two drops that join again at the next jump-in, so the total
    only evaporates), the measured volume falls with the world's by ~25 %, and the pull-off
    force rises as the bridge thins. The model per cycle, from the volume and receding angles
    measured on that cycle's frames, tracks the measured force within twice its stated std in
    every cycle whose sampling did not stall at the peak (measured: |z| < 1.6, model std
    ~0.25 %; a machine loaded enough to stall the in-process simulators near the peak misses
    it, up to 5 % low: such cycles are named and left out, at most 3) and the measured rise
    with the model's rise within 30 %."""
    a, truth, frames, dt, run_file = pull_off_ten_cycles
    assert frames[0] == 1 + 10 * 3 and frames[1:] == (480, 640)    # a dry reference, 3 per cycle
    assert a["units"]["volume"] == "m^3" and a["units"]["model_pull_off_force_per_cycle"] == "N"
    z, f, m = _check(a, truth, 10)
    stalled = _stalled(run_file, 10)
    ok = [c for c in range(10) if c not in stalled]
    assert len(ok) >= 7, f"the sampling stalled at the peak in cycles {stalled}: machine too loaded"
    # a sampled peak can only fall short of the true one, by at most the reported resolution
    res = np.array(a["pull_off_force_resolution"]) / (np.array(a["model_pull_off_force_per_cycle_std"]))
    assert np.all((z[ok] < 2.0) & (z[ok] > -2.0 - res[ok])), (z, res, stalled)
    v = np.array(a["volume"])
    assert np.all(np.diff(v) < 0) and v[-1] < 0.85 * v[0]
    world = [c["volume_at_retract"] for c in truth["cycles"]]
    assert world[-1] < 0.85 * world[0]
    split = [c["transferred_fraction"] for c in truth["cycles"]]
    assert all(0.5 < x < 1.0 for x in split)                         # most stays on the component
    rise_f, rise_m = f[-1] - f[0], m[-1] - m[0]
    assert rise_f > 0 and rise_m > 0 and rise_f == pytest.approx(rise_m, rel=0.3)
    print(f"10-cycle run {dt:.1f} s; z = {np.round(z, 2).tolist()}; stalled cycles {stalled}")
