"""``visa://RESOURCE?backend=FILE.yaml@sim``: a bench file can point a SCPI instrument at a
pyvisa-sim description (tests/data/dmm_34461a_pyvisa_sim.yaml, written for these tests), as
QCoDeS users pass ``visalib="file.yaml@sim"``. Skipped without pyvisa-sim (test extra)."""
import json
from pathlib import Path

import pytest

from capillab.daq.cli import main
from capillab.drivers.errors import ConnectionFailed
from capillab.drivers.transport import TransportConfigError, open_transport, parse_url
from capillab.drivers.voltage_input import ScpiDmm

YAML = Path(__file__).parent / "data" / "dmm_34461a_pyvisa_sim.yaml"


def test_parse_url_takes_a_backend_for_visa_only():
    p = parse_url(f"visa://ASRL1::INSTR?backend={YAML}@sim&timeout=2")
    assert p["target"] == "ASRL1::INSTR" and p["settings"] == {"backend": f"{YAML}@sim"}
    assert p["timeout"] == 2.0
    assert parse_url("visa://TCPIP0::127.0.0.1::5025::SOCKET?backend=@py")["settings"] == {"backend": "@py"}
    assert parse_url("visa://TCPIP0::127.0.0.1::5025::SOCKET")["settings"] == {}


@pytest.mark.parametrize("url", ["visa://ASRL1::INSTR?backend=dmm.yaml",          # no @lib
                                 "visa://ASRL1::INSTR?backend=dmm.yaml@py",       # a file, not @sim
                                 "visa://ASRL1::INSTR?backend=dmm.txt@sim",       # not a YAML
                                 "visa://ASRL1::INSTR?backend=@nonsense",
                                 "tcp://127.0.0.1:5025?backend=@sim",             # visa only
                                 "visa://ASRL1::INSTR?visalib=@sim"])             # unknown key
def test_bad_backends_are_refused_before_opening(url):
    with pytest.raises(TransportConfigError):
        parse_url(url)


def test_missing_yaml_is_a_connection_failure(tmp_path):
    with pytest.raises(ConnectionFailed, match="does not exist"):
        open_transport(f"visa://ASRL1::INSTR?backend={tmp_path / 'none.yaml'}@sim", "dmm")


def test_scpi_dmm_reads_through_pyvisa_sim():
    pytest.importorskip("pyvisa_sim")
    t = open_transport(f"visa://ASRL1::INSTR?backend={YAML}@sim", "dmm", timeout=1.0)
    d = ScpiDmm(t, name="dmm")
    try:
        assert d.identity()["idn"].startswith("Keysight Technologies,34461A")
        assert list(d.read()) == [1.2345]
        t.write(b"NOT:A:COMMAND\n")
        assert d.query("SYST:ERR?") == '-113,"Undefined header"'
        assert d.query("SYST:ERR?") == '+0,"No error"'
    finally:
        d.close()


def test_check_connect_on_a_bench_file_whose_dmm_is_pyvisa_sim(tmp_path, capsys):
    pytest.importorskip("pyvisa_sim")
    bench = tmp_path / "bench.toml"
    bench.write_text('[bench]\nname = "pyvisa-sim dmm"\n\n[instruments.dmm]\ndriver = "scpi-dmm"\n'
                     f'url = "visa://TCPIP0::192.0.2.10::5025::SOCKET?backend={YAML.as_posix()}@sim"\n')
    assert main(["check", "--bench", str(bench)]) == 0
    capsys.readouterr()
    assert main(["check", "--bench", str(bench), "--connect", "--json"]) == 0
    entry = json.loads(capsys.readouterr().out)["instruments"]["dmm"]
    assert entry["ok"] and entry["error"] == ""
    assert entry["identity"]["idn"].startswith("Keysight Technologies,34461A")
    assert entry["readings"]["voltage_0"] == {"value": 1.2345, "units": "V"}
