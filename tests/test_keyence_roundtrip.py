"""The LK-G driver against its independently written simulator, over a pty with pyserial."""
import time

import numpy as np
import pytest

from capillab.drivers.errors import InstrumentTimeout, OutOfRange, ProtocolError
from capillab.drivers.keyence_lkg import KeyenceLKG
from capillab.drivers.transport import open_transport
from capillab.simulators.bench import SimulatedBench


@pytest.fixture
def served():
    benches = []

    def start(name="keyence-lkg3000", timeout=0.5, **kw):
        bench = SimulatedBench.start(name)
        benches.append(bench)
        url = bench.config["instruments"][name]["url"]
        drv = KeyenceLKG(open_transport(url, name, timeout=timeout), name=name,
                         variant=name.split("-")[1], **kw)
        benches.append(drv)
        return bench, drv

    yield start
    for b in reversed(benches):
        (b.close if isinstance(b, KeyenceLKG) else b.stop)()


def frozen(world, deflection):
    world.deflection = deflection
    world.advance = lambda: None


def test_unit_read_at_connect_and_values_in_metres_in_both_display_units(served):
    """Manual p. 5-6: same deflection, display in um (simulator start) or mm (after SW,OG):
    the driver reads the unit and returns the same metres."""
    bench, d = served()
    frozen(bench.world, 0.25e-3)
    assert np.mean([d.read() for _ in range(40)]) == pytest.approx(0.25e-3, abs=5e-9)
    assert d.identity()["display_unit_text"] == "0.01um"
    d.set_display_unit("0.0001mm")
    assert bench.instrument.display[1] == 2
    assert np.mean([d.read() for _ in range(40)]) == pytest.approx(0.25e-3, abs=1e-7)


def test_wrong_bench_display_unit_is_caught(served):
    """Manual p. 5-6: with the bench saying mm and the controller showing um, the decimals do
    not fit: a ProtocolError, not a 1000x wrong number."""
    bench, d = served(display_unit="0.0001mm")
    frozen(bench.world, 0.1e-3)
    with pytest.raises(ProtocolError, match="decimals"):
        d.read()
    assert any("0.01um" in w for w in d.warnings)


def test_offset_reset_and_auto_zero_round_trip(served):
    """Manual p. 5-6 setting format (%+07d) and cmstkmodlab's VR in general mode."""
    bench, d = served()
    frozen(bench.world, 0.2e-3)
    d.set_offset(0.5e-3)
    assert d.offset() == pytest.approx(0.5e-3)
    assert bench.instrument.offset_m[1] == pytest.approx(0.5e-3)
    assert d.read() == pytest.approx(0.7e-3, abs=5e-8)
    d.set_offset(0.0)
    d.auto_zero(True)
    assert abs(d.read()) < 5e-8
    d.reset()
    assert bench.instrument.zero_m[1] is None and bench.instrument.mode == "R0"
    assert d.read() == pytest.approx(0.2e-3, abs=5e-8)


def test_storage_download_with_progress_recovers_the_world(served):
    """StressHeadLKG5000.cpp sequence; one plain AO line; progress while it arrives."""
    bench, d = served(download_idle=1.0)
    assert d.set_sampling_period(1e-3) == 1e-3
    d.configure_storage(200)
    d.storage_clear()
    d.storage_start()
    time.sleep(0.25)
    d.storage_stop()
    assert d.storage_status() == (0, 200)
    seen = []
    data = d.storage_download(progress=lambda n, total: seen.append((n, total)))
    assert data.shape == (200,) and np.all(np.isfinite(data))
    assert seen[-1] == (200, 200)
    assert np.std(data - bench.world.deflection) < 3e-8
    assert sum(len(c) for c in d.storage_download_chunks(chunk=64)) == 200


def test_lkg5000_storage_round_trip(served):
    """LK-G5000: SW,CA code 8 = 1 ms (LaserMetaData), SW,CF + SW,OK, AO,01, R0 restart."""
    bench, d = served("keyence-lkg5000", timeout=0.2)
    # a quicker restart than the controller's 0.6 s (tests/test_sim_keyence.py checks that one),
    # still longer than the link's timeout: each R0 is waited for as a restart, not timed out
    bench.instrument.r0_delay = 0.3
    frozen(bench.world, 10e-6)
    assert d.read() == pytest.approx(10e-6, abs=5e-8)
    assert d.set_sampling_period(1e-3) == 1e-3
    assert bench.instrument.sampling_code == 8
    d.configure_storage(50, every=2)
    assert bench.instrument.store_every == 2 and bench.instrument.store_outputs == {1}
    d.storage_clear()
    d.storage_start()
    time.sleep(0.12)
    d.storage_stop()
    data = d.storage_download()     # stored samples come from the world's history (at rest)
    assert data.shape == (50,) and np.all(np.abs(data - np.median(data)) < 5e-8)
    assert np.all(np.abs(data) < 1e-6)


@pytest.mark.parametrize("fault", ["nan", "inf", "garble"])
def test_invalid_values_from_the_simulator_are_protocol_errors(served, fault):
    """Issue 11: NaN, inf or garbled -> ProtocolError naming instrument, command and reply."""
    bench, d = served()
    d.connect()
    bench.instrument.value_fault = fault
    with pytest.raises(ProtocolError) as exc:
        d.read()
    assert "keyence-lkg3000" in str(exc.value) and "M1" in str(exc.value)


@pytest.mark.parametrize("fault", ["over", "under", "no-data"])
def test_out_of_range_and_no_data_raise(served, fault):
    """Manual p. 5-6 / issue 11: never a number from read() for them."""
    bench, d = served()
    d.connect()
    bench.instrument.value_fault = fault
    with pytest.raises(OutOfRange):
        d.read()
    assert d.read_output().status == fault


def test_a_stalled_download_is_noticed_within_the_idle_timeout(served):
    """Idle timeout (issue 12 item 5): a reply that stops arriving fails after download_idle,
    not after the long overall limit of a 65,536-point download."""
    bench, d = served(download_idle=0.25, timeout=0.2)     # the idle limit is the longer of the two
    d.configure_storage(100)
    d.storage_clear()
    d.storage_start()
    time.sleep(0.05)
    d.storage_stop()
    bench.instrument.stall_download = True
    t0 = time.monotonic()
    with pytest.raises(InstrumentTimeout, match="idle"):
        d.storage_download(expected=65536)
    assert time.monotonic() - t0 < 1.5
