"""``capillab check --connect`` against every simulated instrument (issue 12): each answers as
its bench file says, with SI readings in the JSON; nothing moves or switches on."""
import json

import pytest

from capillab.daq.cli import main
from capillab.simulators.bench import INSTRUMENTS

UNITS = {"position": "m", "displacement": "m", "force": "N", "output_on": "", "voltage_0": "V"}


@pytest.mark.parametrize("name", sorted(INSTRUMENTS) + ["pull-off", "harmonic"])
def test_check_connect_on_every_simulated_instrument(name, capsys):
    assert main(["check", "--sim", name, "--connect", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)["instruments"]
    assert report and all(e["ok"] for e in report.values()), report
    for entry in report.values():
        assert entry["error"] == "", entry
        # a derived drive (generator + amplifier + stack) has nothing to read without output
        assert entry["readings"] or entry["driver"] in ("piezo", "pi-wave-drive"), entry
        for key, reading in entry["readings"].items():
            if key in UNITS:
                assert reading["units"] == UNITS[key]


def test_check_refuses_a_bad_file_and_reports_an_unreachable_instrument(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[instruments.stage]\ndriver = "pi-gcs2"\nurl = "tcp://127.0.0.1:1"\nbaud = 9600\n')
    assert main(["check", "--bench", str(bad)]) == 2
    assert "instruments.stage.baud: unknown key" in capsys.readouterr().err
    good = tmp_path / "good.toml"
    good.write_text('[instruments.stage]\ndriver = "pi-gcs2"\nurl = "tcp://127.0.0.1:1"\n')
    assert main(["check", "--bench", str(good), "--connect", "--json"]) == 1
    entry = json.loads(capsys.readouterr().out)["instruments"]["stage"]
    assert entry["ok"] is False and "stage" in entry["error"]


def test_check_refuses_a_protocol_key_no_protocol_has(tmp_path, capsys):
    """A misspelt [protocol] key: 'check' refuses it as 'run' would (it said 'valid'), naming
    the key by its place in the file, with its near match."""
    bench = tmp_path / "b.toml"
    bench.write_text('[instruments.stage]\ndriver = "pi-gcs2"\nurl = "tcp://127.0.0.1:1"\n'
                     '[protocol]\napproach_limt = 0.0047\nmax_sample_gap = 0.2\n')
    assert main(["check", "--bench", str(bench)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["capillab: protocol.approach_limt: not a setting of any protocol (did you mean approach_limit?)"]
    assert main(["run", "pull-off", "--bench", str(bench), "--out", str(tmp_path / "runs")]) == 2
    assert "protocol.approach_limt: unknown setting" in capsys.readouterr().err
