"""A real ``capillab run pull-off --sim`` killed with SIGKILL mid-run: ``analyze`` reports the
cycles completed before the crash, marked unfinished; ``recover`` gives a ``crashed`` copy that
plain h5py opens and that analyses the same (issue 11, "Done when")."""
import json
import subprocess
import sys
import time

import h5py
import pytest
from clirun import run_cli as cli
from conftest import PULL_OFF_FAST

# the run is a real child (it is what is killed); reading what it left is done in this process


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_kill_9_during_a_pull_off_keeps_the_finished_cycles(tmp_path):
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "capillab.daq.cli", "run", "pull-off", "--sim", "--speed", "6",
                             "--yes", "--out", str(tmp_path), "--set", "cycles=3", *PULL_OFF_FAST],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # the engine logs each event as it records it (each event flushes the file): killed at
        # the second cycle's contact, the first cycle and the second's approach are on disk,
        # and the second cannot end before the kill (its retract takes another second at x6)
        for line in proc.stderr:
            if "contact (cycle 2)" in line:
                break
            assert time.monotonic() - t0 < 40, "the second cycle never made contact"
    finally:
        proc.kill()
        proc.wait()
    path = next(tmp_path.glob("*.h5"))
    with pytest.raises(OSError):
        h5py.File(path, "r")                      # the dead writer's flag: SWMR or recover only
    code, out, err = cli("analyze", str(path), "--json")
    assert code == 0, err
    result = json.loads(out)
    assert "unfinished" in err and result["unfinished"] is True
    assert result["status"] == "running"
    assert result["cycles"] == 1 and result["incomplete_cycles"] == 1
    force = result["pull_off_force"][0]
    assert 0.5 * result["model_pull_off_force"] < force < 1.5 * result["model_pull_off_force"]
    # the instruments' identities were written as the file opened: the beam's 3 % tolerance is
    # in the finished cycle's std, and the volume is the frames', not the sample's
    stiff = [c for c in result["pull_off_force_budget"][0] if c["name"] == "beam stiffness"]
    assert stiff and stiff[0]["contribution"] == pytest.approx(0.03 * force, rel=1e-9)
    assert "instrument_flags" not in result and "input_flags" not in result
    assert result["model_inputs"] == "camera"

    code, out, err = cli("recover", str(path))
    assert code == 0, err
    clean = out.strip()
    with h5py.File(clean, "r") as f:
        assert f.attrs["status"] == "crashed"
        n = {k: f[f"streams/{k}/time"].shape[0] for k in ("force", "deflection", "stage_position")}
        assert n["force"] == n["deflection"]      # sampled together, flushed together
        last = {k: f[f"streams/{k}/time"][n[k] - 1] for k in n}
        point = f["flush_points"][-1][0]           # every stream complete up to the flush point
        assert all(t <= point for t in last.values()) and point - min(last.values()) < 0.1
    code, out, err = cli("analyze", clean, "--json")
    again = json.loads(out)
    assert code == 0 and again["status"] == "crashed" and again["unfinished"] is True
    assert again["pull_off_force"] == result["pull_off_force"]
