"""The simulated LK-G3000/LK-G5000 over its pty, spoken to with raw bytes (no driver)."""
import time

import numpy as np
import pytest
import serial

from capillab.simulators.bench import SimulatedBench


def open_sim(name):
    bench = SimulatedBench.start(name)
    path = bench.config["instruments"][name]["url"][len("serial://"):].split("?")[0]
    return bench, serial.Serial(path, 115200, timeout=2)


@pytest.fixture
def lkg():
    bench, port = open_sim("keyence-lkg3000")
    yield port, bench.world, bench.instrument
    port.close()
    bench.stop()


def ask(port, text):
    port.write(text.encode() + b"\r")
    return port.read_until(b"\r").decode().rstrip("\r")


def test_modes_are_echoed_and_enforced(lkg):
    """cmstkmodlab Keyence.cpp: Q0/R0 echoed; settings only in Q0, M<n> only in R0; manual
    p. 5-5 error codes 01 (status) and 00 (command)."""
    p, _, _ = lkg
    assert ask(p, "SW,CA,0") == "ER,SW,01"
    assert ask(p, "Q0") == "Q0"
    assert ask(p, "SW,CA,0") == "SW,CA"
    assert ask(p, "SR,CA") == "SR,CA,0"
    assert ask(p, "M1") == "ER,M1,01"
    assert ask(p, "VR,1") == "ER,VR,01"          # reset belongs to general mode
    assert ask(p, "R0") == "R0"
    assert ask(p, "VR,1") == "VR"
    assert ask(p, "ZZ") == "ER,ZZ,00"
    assert ask(p, "m1").startswith("M1,")       # manual p. 5-5: lower case accepted


def test_values_are_in_the_display_unit_and_follow_it(lkg):
    """Manual p. 5-6: sign + 7 characters, decimals placed by the display setting. Starts at
    0.01 um (code 5); SW,OG,1,2 switches to 0.0001 mm."""
    p, world, _ = lkg
    world.deflection = 0.25e-3
    world.advance = lambda: None
    assert ask(p, "Q0") == "Q0" and ask(p, "SR,OG,1") == "SR,OG,1,5"
    ask(p, "R0")
    um = [ask(p, "M1").split(",")[1] for _ in range(200)]
    assert all(len(v) == 8 and v[0] in "+-" and v[-3] == "." for v in um)
    values = np.array([float(v) for v in um]) * 1e-6
    assert values.mean() == pytest.approx(0.25e-3, abs=3e-9)
    assert 5e-9 < values.std() < 15e-9
    ask(p, "Q0")
    assert ask(p, "SW,OG,1,2") == "SW,OG"
    assert ask(p, "SW,OG,1,7") == "ER,SW,22"
    ask(p, "R0")
    mm = ask(p, "M1").split(",")[1]
    assert mm.startswith("+00.25") and len(mm) == 8


def test_out_of_range_beyond_1mm(lkg):
    """Manual p. 5-6: +FFFFFFF / -FFFFFFF."""
    p, world, _ = lkg
    world.advance = lambda: None
    world.deflection = 1.2e-3
    assert ask(p, "M1") == "M1,+FFFFFFF"
    world.deflection = -1.5e-3
    assert ask(p, "M0").split(",")[1] == "-FFFFFFF"


def test_setting_values_are_sign_and_six_digits(lkg):
    """Manual p. 5-6: the setting change format has no decimal point; the check format has
    one. 1000 steps of 0.01 um is 10 um."""
    p, world, _ = lkg
    world.deflection = 0.0
    world.advance = lambda: None
    ask(p, "Q0")
    assert ask(p, "SW,OF,1,+01.0000") == "ER,SW,22"
    assert ask(p, "SW,OF,1,+1000") == "ER,SW,22"
    assert ask(p, "SW,OF,1,+001000") == "SW,OF"
    assert ask(p, "SR,OF,1") == "SR,OF,1,+0010.00"
    assert ask(p, "SW,CA,9") == "ER,SW,22"
    assert ask(p, "SW,OC,1,0,9") == "SW,OC"
    assert ask(p, "SW,OC,1,0,10") == "ER,SW,22"
    ask(p, "R0")
    assert abs(float(ask(p, "M1").split(",")[1]) - 10.0) < 0.05


def test_storage_is_one_plain_ao_line(lkg):
    """StressHeadLKG5000.cpp / LaserMetaData: AQ, AS, AN, AP, AO,<out>; the chunked
    AO,out,start,count is not a command (parameter count error)."""
    p, world, _ = lkg
    ask(p, "Q0")
    ask(p, "SW,CA,5")        # 1 ms
    assert ask(p, "SW,CI,1,00100,0") == "SW,CI"
    ask(p, "R0")
    assert ask(p, "AQ") == "AQ"
    assert ask(p, "AS") == "AS"
    time.sleep(0.05)
    state, count = ask(p, "AN").split(",")[1:]
    assert state == "1" and 20 < int(count) < 100
    time.sleep(0.1)
    state, count = ask(p, "AN").split(",")[1:]
    assert state == "0" and int(count) == 100   # full
    data = ask(p, "AO,1").split(",")[1:]
    assert len(data) == 100 and all(len(v) == 8 for v in data)
    assert ask(p, "AO,1,00010,00005") == "ER,AO,21"


def test_value_faults_and_a_stalled_download(lkg):
    """Fault hooks (issue 11 item 6): NaN / garbled / no-data values, and an AO reply that
    stops half-way without its CR."""
    p, world, sim = lkg
    sim.value_fault = "nan"
    assert ask(p, "M1") == "M1,nan"
    sim.value_fault = "garble"
    assert ask(p, "M0") == "M0,+0#2.3x5,+0#2.3x5"
    sim.value_fault = "no-data"
    assert ask(p, "M1") == "M1,XXXXXXXX"
    sim.value_fault = None
    ask(p, "AQ")
    ask(p, "AS")
    time.sleep(0.01)
    ask(p, "AP")
    sim.stall_download = True
    p.write(b"AO,1\r")
    p.timeout = 0.15                     # the partial reply comes at once; then silence
    part = p.read_until(b"\r")
    assert part.startswith(b"AO,") and not part.endswith(b"\r")


def test_lkg5000_variant():
    """LK-G5000 public user code: two-digit outputs (MS,01), sampling codes 0..8, storage
    SW,CF,<7 digits>,<2 digits> + SW,OK,<out>,1 and AO,01; R0 restarts measuring (~0.6 s);
    errors 61/62 (assumed)."""
    bench, p = open_sim("keyence-lkg5000")
    try:
        assert ask(p, "MS,01").startswith("MS,01,")
        assert ask(p, "MS,1") == "ER,MS,62"
        assert ask(p, "MS,07") == "ER,MS,62"
        assert ask(p, "MA").count(",") == 2
        assert ask(p, "Q0") == "Q0"
        assert ask(p, "SW,CA,8") == "SW,CA"
        assert ask(p, "SW,CA,9") == "ER,SW,62"
        assert ask(p, "SW,CF,0000050,00") == "SW,CF"
        assert ask(p, "SW,CF,1200001,00") == "ER,SW,62"
        assert ask(p, "SW,CF,50,00") == "ER,SW,62"
        assert ask(p, "SW,OK,01,1") == "SW,OK"
        t0 = time.monotonic()
        assert ask(p, "R0") == "R0"
        assert time.monotonic() - t0 > 0.55
        ask(p, "AQ")
        ask(p, "AS")
        time.sleep(0.08)
        assert ask(p, "AN") == "AN,0,50"
        assert len(ask(p, "AO,01").split(",")) == 51
        assert ask(p, "AO,02") == "ER,AO,62"          # output 2 was not enabled with SW,OK
    finally:
        p.close()
        bench.stop()
