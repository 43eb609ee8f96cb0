"""The command line: exit codes, one-line errors without tracebacks, model commands."""
import json
import socket

import h5py
import pytest
from clirun import run_cli

from capillab.daq.cli import main

# Every command here runs in this process through the entry point's ``main`` (tests/clirun.py):
# what is tested is exit codes and messages. The real command line's process is tested by
# tests/test_cli_output.py's window, tests/test_readme_quick_start.py and the signal tests.

def one_clean_line(stderr):
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    assert "Traceback" not in stderr
    return lines[-1]


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert "capillab 0.1.0" in capsys.readouterr().out


def test_unknown_protocol_exits_2():
    code, out, err = run_cli("run", "nonsense", "--sim")
    assert code == 2
    assert "unknown protocol 'nonsense'" in one_clean_line(err)


def test_malformed_config_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("cycles = = 3\n")
    code, _, err = run_cli("run", "pull-off", "--sim", "--config", str(bad), "--out", str(tmp_path))
    assert code == 2 and "malformed TOML" in one_clean_line(err)


@pytest.mark.parametrize("setting, message", [
    ("cycles=two", "expected an integer"), ("retract_speed=fast", "cannot read"),
    ("retract_speed=20um", "is not a quantity in m/s"), ("bogus=1", "unknown setting"),
])
def test_bad_settings_exit_2(tmp_path, setting, message):
    code, _, err = run_cli("run", "pull-off", "--sim", "--set", setting, "--out", str(tmp_path))
    assert code == 2 and message in one_clean_line(err)


def test_bench_config_errors_exit_2(tmp_path):
    bench = tmp_path / "bench.toml"
    bench.write_text('[instruments.x]\ndriver = "warp-drive"\nurl = "tcp://127.0.0.1:1"\n')
    code, _, err = run_cli("run", "pull-off", "--bench", str(bench), "--out", str(tmp_path))
    assert code == 2 and "warp-drive" in one_clean_line(err)
    code, _, err = run_cli("run", "pull-off", "--out", str(tmp_path))
    assert code == 2 and "--bench" in one_clean_line(err)


def test_unreachable_instrument_exits_1_with_a_failed_run_file(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    bench = tmp_path / "bench.toml"
    bench.write_text(f"""
[instruments.beam_sensor]
driver = "keyence-lkg3000"
url = "serial:///dev/no-such-tty"
[instruments.stage]
driver = "pi-gcs2"
url = "tcp://127.0.0.1:{port}"
[instruments.force]
driver = "cantilever"
sensor = "beam_sensor"
stiffness = "5 N/m"
[roles]
force = "force"
stage = "stage"
[protocol]
approach_start = 5e-3
approach_limit = 4e-3
""")
    code, out, err = run_cli("run", "pull-off", "--bench", str(bench), "--out", str(tmp_path), "--json")
    assert code == 1
    assert "Traceback" not in err
    result = json.loads(out)
    assert result["status"] == "failed"
    with h5py.File(result["run_file"], "r") as f:
        assert f.attrs["status"] == "failed"
        assert "cannot connect" in f.attrs["reason"] and "no-such-tty" in f.attrs["reason"]


def test_analyze_and_info_on_bad_files(tmp_path):
    code, _, err = run_cli("analyze", str(tmp_path / "none.h5"))
    assert code == 2 and "no such file" in one_clean_line(err)
    code, _, err = run_cli("info", str(tmp_path / "none.h5"))
    assert code == 2


def test_sim_list():
    code, out, _ = run_cli("sim", "list")
    assert code == 0
    for name in ("pull-off", "keyence-lkg3000", "keyence-lkg5000", "pi-c863", "pi-e709"):
        assert name in out


def test_model_bridge_json_cylinder():
    code, out, err = run_cli("model", "bridge", "--radius", "100um", "--gap", "100um", "--volume",
                             "3.14159265359e-12", "--surface-tension", "0.072 N/m", "--json")
    assert code == 0, err
    r = json.loads(out)
    assert r["force"] == pytest.approx(-3.14159265e-4 * 0.072, rel=1e-6)
    assert r["contact_angle"] == pytest.approx(90, abs=1e-4)
    for key in ("laplace_force", "tension_force", "pressure", "stiffness", "neck_radius",
                "parabolic_force", "parabolic_stiffness"):
        assert key in r
    assert r["units"]["force"] == "N" and r["units"]["contact_angle"] == "deg"


def test_model_bridge_gap_range_gives_arrays():
    code, out, _ = run_cli("model", "bridge", "--radius", "100um", "--gap", "80um:150um:8", "--volume",
                           "3.14159265359e-12", "--surface-tension", "0.072", "--json")
    r = json.loads(out)
    assert code == 0 and len(r["force"]) == 8 and len(r["gap"]) == 8


def test_model_sphere_plane():
    code, out, err = run_cli("model", "sphere-plane", "--radius", "0.5mm", "--gap", "0", "--volume", "0.05uL",
                             "--surface-tension", "0.072", "--angle-sphere", "30", "--angle-plane", "30", "--json")
    assert code == 0, err
    r = json.loads(out)
    assert r["ruptured"] is False and r["force"] < 0
    assert abs(r["force"]) < abs(r["israelachvili_force"])
    assert 0 < r["filling_angle"] < 90


def test_model_lateral_damping_and_map(tmp_path):
    code, out, _ = run_cli("model", "lateral-damping", "--alpha", "0.18", "--mass-ratio", "99", "--json")
    r = json.loads(out)
    assert code == 0 and r["tau_d"] == pytest.approx(660, rel=0.01) and r["regime"] == "underdamped"
    png = tmp_path / "map.png"
    code, out, err = run_cli("model", "lateral-map", "--alpha", "40:4000:16", "--mass-ratio", "400:1000:14",
                             "--out", str(png), "--json")
    assert code == 0, err
    r = json.loads(out)
    assert len(r["tau_d"]) == 16 and len(r["tau_d"][0]) == 14
    assert png.read_bytes()[:4] == b"\x89PNG"
    # without --json, the map as a table: a row per alpha, a column per mass ratio (it failed
    # with "float() argument must be ... not 'list'" after writing the PNG)
    code, out, err = run_cli("model", "lateral-map", "--alpha", "40:4000:3", "--mass-ratio", "400:1000:2")
    lines = out.strip().splitlines()
    assert code == 0, err
    assert lines[0] == "tau_d alpha down, mass_ratio across" and len(lines) == 1 + 1 + 3
    assert lines[1].split() == ["400", "1000"] and lines[2].split()[0] == "40"


def test_model_kelvin_voigt_and_lateral_stiffness():
    code, out, err = run_cli("model", "kelvin-voigt", "--radius", "0.75mm", "--gap", "0.25mm", "--volume",
                             "0.4418 uL", "--liquid", "R47V500", "--json")
    assert code == 0, err
    r = json.loads(out)
    assert r["stiffness"] > 0 and r["damping"] > 0 and r["mass"] > 0 and r["resonance_frequency"] > 0
    code, out, _ = run_cli("model", "lateral-stiffness", "--shape", "square", "--size", "380um", "--gap",
                           "50um", "--surface-tension", "0.425", "--json")
    assert code == 0 and json.loads(out)["stiffness"] == pytest.approx(2 * 380e-6 * 0.425 / 50e-6)


@pytest.mark.parametrize("args, message", [
    (["bridge", "--radius", "-1", "--gap", "100um", "--volume", "1e-12", "--surface-tension", "0.072"],
     "radius"),
    (["sphere-plane", "--radius", "1mm", "--gap", "0", "--volume", "1e-12", "--surface-tension", "0.072",
      "--angle-sphere", "200"], "between 0 and 180"),
    (["bridge", "--radius", "1mm", "--volume", "1e-12", "--surface-tension", "0.072"], "--gap is required"),
    (["sphere-plane", "--radius", "1mm", "--gap", "0", "--volume", "1e-12", "--liquid", "mercury",
      "--angle-sphere", "20"], "unknown liquid"),
])
def test_model_out_of_domain_exits_2(args, message):
    code, out, err = run_cli("model", *args)
    assert code == 2
    assert message in one_clean_line(err)


def test_model_meniscus_cone_over_a_cavity():
    code, out, err = run_cli("model", "meniscus", "--solid", "cone", "--half-angle", "50", "--lower", "cavity",
                             "--cavity-angle", "60", "--cavity-radius", "0.4mm", "--gap", "10um:40um:4",
                             "--volume", "1e-10", "--surface-tension", "0.072", "--angle-sphere", "30", "--json")
    assert code == 0, err
    r = json.loads(out)
    assert len(r["force"]) == 4 and all(f < 0 for f in r["force"])


def test_model_meniscus_little_liquid_in_a_cavity_is_a_solver_failure_not_a_rupture():
    # 2 nL in a 39 nL cavity: the solver finds no meniscus, not even at contact, so there is
    # no branch to follow to a rupture; that is exit 1 and said so, never "ruptured, force 0"
    code, out, err = run_cli("model", "meniscus", "--solid", "cone", "--half-angle", "50", "--lower", "cavity",
                             "--cavity-angle", "60", "--cavity-radius", "0.4mm", "--gap", "10um", "--volume", "2e-12",
                             "--surface-tension", "0.072", "--angle-sphere", "30", "--json")
    assert code == 1 and out == ""
    assert "solver failed" in one_clean_line(err) and "cannot tell a rupture" in one_clean_line(err)


def test_model_pinned_bridge_without_solution_exits_1():
    code, out, err = run_cli("model", "bridge", "--radius", "100um", "--gap", "500um", "--volume", "1e-14",
                             "--surface-tension", "0.072")
    assert code == 1 and out == ""
    assert "no solution" in one_clean_line(err) and "no pinned meniscus" in one_clean_line(err)


def test_run_help_lists_every_protocol_and_explains_set_and_operator():
    from capillab.protocols import PROTOCOLS

    code, out, err = run_cli("run", "--help")
    assert code == 0, err
    listed = out.split("protocols (capillab protocols NAME", 1)[1]
    for name in PROTOCOLS:
        assert f"\n  {name} " in listed
    options = out.split("options:", 1)[1]
    assert "retract_speed=20um/s" in options and "recorded in the run file" in options


def test_every_model_option_has_help_and_protocol_summaries_are_whole_and_own():
    import argparse

    from capillab import protocols
    from capillab.daq.cli import build_parser

    parser = build_parser()
    model = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices["model"]
    for action in model._actions:
        assert action.help, action.option_strings
    texts = [protocols.summary(name) for name in protocols.PROTOCOLS]
    assert all(t.endswith(".") for t in texts)
    assert len(set(texts)) == len(texts)            # calibrate-shuttle/-camera have their own


def test_an_identity_query_that_fails_leaves_a_failed_run_file_saying_why(tmp_path, monkeypatch):
    """The instruments' identities are queried with the connection, before the run file opens:
    a query that fails is a failed run whose file says why (it left a 0-byte file)."""
    from capillab.analysis.runfile import read_run
    from capillab.daq.instruments import Instruments
    from capillab.daq.session import RunRequest, run_session

    def broken(self):
        raise RuntimeError("identity query broke")

    monkeypatch.setattr(Instruments, "identities", broken)
    out = run_session(RunRequest("calibrate-camera", sim=True, out_dir=str(tmp_path), assume_yes=True,
                                 overrides={"frames": 2}))
    assert out.status == "failed" and "identity query broke" in out.reason
    run = read_run(out.run_file)
    assert run.status == "failed" and "identity query broke" in run.attrs["reason"]
