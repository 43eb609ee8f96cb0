"""The simulated LK-G3000/LK-G5000 over its pty, spoken to with raw bytes."""
import time

import numpy as np
import pytest
import serial

from capillab.simulators.bench import SimulatedBench


@pytest.fixture
def lkg():
    bench = SimulatedBench.start("keyence-lkg3000")
    path = bench.config["instruments"]["keyence-lkg3000"]["url"][len("serial://"):].split("?")[0]
    port = serial.Serial(path, 115200, timeout=1)
    yield port, bench.world
    port.close()
    bench.stop()


def ask(port, text):
    port.write(text.encode() + b"\r")
    return port.read_until(b"\r").decode().rstrip("\r")


def test_modes_are_echoed_and_enforced(lkg):
    p, _ = lkg
    assert ask(p, "SW,CA,0") == "ER,SW,01"
    assert ask(p, "Q0") == "Q0"
    assert ask(p, "SW,CA,0") == "SW,CA"
    assert ask(p, "SR,CA") == "SR,CA,0"
    assert ask(p, "M1") == "ER,M1,01"
    assert ask(p, "R0") == "R0"
    assert ask(p, "ZZ") == "ER,ZZ,00"


def test_reading_follows_the_world_with_10nm_noise(lkg):
    p, world = lkg
    world.deflection = 0.25e-3
    world.advance = lambda: None
    values = np.array([float(ask(p, "M1").split(",")[1]) for _ in range(200)]) * 1e-3
    assert values.mean() == pytest.approx(0.25e-3, abs=3e-9)
    assert 5e-9 < values.std() < 15e-9


def test_out_of_range_beyond_1mm(lkg):
    p, world = lkg
    world.advance = lambda: None
    world.deflection = 1.2e-3
    assert ask(p, "M1") == "M1,+FFFFFFF"
    world.deflection = -1.5e-3
    assert ask(p, "M0").split(",")[1] == "-FFFFFFF"


def test_parameter_range_error(lkg):
    p, _ = lkg
    ask(p, "Q0")
    assert ask(p, "SW,CA,9") == "ER,SW,22"


def test_storage_counts_at_the_sampling_period(lkg):
    p, world = lkg
    ask(p, "Q0")
    ask(p, "SW,CA,5")        # 1 ms
    ask(p, "SW,CI,1,00100,0")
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
    assert len(data) == 100
    chunk = ask(p, "AO,1,00010,00005").split(",")[1:]
    assert len(chunk) == 5


def test_lkg5000_variant():
    bench = SimulatedBench.start("keyence-lkg5000")
    path = bench.config["instruments"]["keyence-lkg5000"]["url"][len("serial://"):].split("?")[0]
    p = serial.Serial(path, 115200, timeout=1)
    try:
        assert ask(p, "MS,01").startswith("MS,01,")
        assert ask(p, "MS,07") == "ER,MS,62"
        assert ask(p, "MA").count(",") == 2
    finally:
        p.close()
        bench.stop()
