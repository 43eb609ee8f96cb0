"""Provenance (issue 28): the analysis made during the run is kept as v000, ``analyze
--write`` appends v001, v002; ``analyze --version N`` reproduces version N; every file has a
uid and every version the code identity (capillab, git commit, package versions)."""
import json
import shutil
import uuid

import h5py
import pytest
from test_nexus_files import make_run

from capillab.analysis.provenance import software
from capillab.analysis.runfile import read_run
from capillab.analysis.versions import list_versions
from capillab.daq.cli import main


@pytest.fixture
def run_file(tmp_path):
    return make_run(tmp_path / "p.h5")


def test_write_twice_keeps_v000_and_version_0_reproduces_the_run(run_file, capsys):
    own = read_run(run_file).results
    assert main(["analyze", str(run_file), "--write", "--json"]) == 0
    assert main(["analyze", str(run_file), "--sample", "theta_gripper_deg=20", "--write", "--json"]) == 0
    capsys.readouterr()
    versions = list_versions(run_file)
    assert [v["version"] for v in versions] == [0, 1, 2]
    assert versions[0]["results"] == own
    with h5py.File(run_file, "r") as f:
        assert sorted(f["analyses"]) == ["v000", "v001", "v002"]
        assert json.loads(f["results"].attrs["json"]) == versions[2]["results"]
        assert "analysis_v002" in f["entry"]
    assert main(["analyze", str(run_file), "--version", "0", "--json"]) == 0
    out = capsys.readouterr()
    assert "reproduces analysis version 0" in out.err
    assert json.loads(out.out)["model_pull_off_force"] == pytest.approx(own["model_pull_off_force"])
    # version 2 was made with theta 20: its parameters are reused
    assert main(["analyze", str(run_file), "--version", "2", "--json"]) == 0
    out = capsys.readouterr()
    assert "reproduces analysis version 2" in out.err
    assert json.loads(out.out)["model_pull_off_force"] > own["model_pull_off_force"]
    # a stored version that the code no longer reproduces is said so, exit 1
    with h5py.File(run_file, "r+") as f:
        a = f["analyses/v001"].attrs
        r = json.loads(a["results"])
        r["model_pull_off_force"] *= 2
        a["results"] = json.dumps(r)
    assert main(["analyze", str(run_file), "--version", "1"]) == 1
    assert "does not reproduce analysis version 1: model_pull_off_force" in capsys.readouterr().err
    assert main(["analyze", str(run_file), "--version", "7"]) == 2
    assert "no analysis version 7 (versions: 0, 1, 2)" in capsys.readouterr().err
    assert main(["analyze", str(run_file), "--version", "0", "--set", "contact_force=1e-5"]) == 2
    capsys.readouterr()


def test_info_shows_uid_software_and_any_version(run_file, capsys):
    assert main(["analyze", str(run_file), "--sample", "theta_gripper_deg=20", "--write"]) == 0
    capsys.readouterr()
    assert main(["info", str(run_file), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert uuid.UUID(info["uid"]).version == 4
    assert [a["version"] for a in info["analyses"]] == [0, 1]
    assert info["software"]["packages"]["h5py"] == h5py.__version__
    assert main(["info", str(run_file)]) == 0
    text = capsys.readouterr().out
    assert "v000" in text and "v001" in text and info["uid"] in text
    assert main(["info", str(run_file), "--version", "1", "--json"]) == 0
    v1 = json.loads(capsys.readouterr().out)
    assert v1["changed"] == {"sample.theta_gripper_deg": [30.0, 20.0]}
    assert set(v1["software"]["packages"]) >= {"numpy", "scipy", "h5py", "opencv"}
    assert main(["info", str(run_file), "--version", "0"]) == 0
    assert "v000" in capsys.readouterr().out
    assert main(["info", str(run_file), "--version", "5"]) == 2


def test_code_identity_and_uids(tmp_path):
    code = software()
    assert code["capillab"] and set(code["packages"]) >= {"numpy", "scipy", "h5py", "opencv"}
    if shutil.which("git") and "git_commit" in code:   # installed from a checkout
        assert len(code["git_commit"]) == 40 and isinstance(code["git_dirty"], bool)
    a, b = make_run(tmp_path / "a.h5", results=False), make_run(tmp_path / "b.h5", results=False)
    assert read_run(a).uid != read_run(b).uid
    shutil.copy(a, tmp_path / "c.h5")
    assert read_run(tmp_path / "c.h5").uid == read_run(a).uid      # a copy is the same run
