"""The field's own SCPI clients against the simulated 33220A and 34461A, over real TCP
(simulators.server.TcpServer, the served path) through pyvisa-py: PyMeasure's Agilent33220A and
HP34401A, QCoDeS' Keysight34461A. One test per exchange; every setting is followed by an empty
error queue read through the client (``SYST:ERR?``), so a command the simulator refuses cannot
pass silently. Each client is skipped when its package is not installed (test extra)."""
import pytest

from capillab.simulators.scpi_sim import Agilent33220ASim, Dmm34461ASim
from capillab.simulators.server import TcpServer

pytest.importorskip("pyvisa_py")


def _resource(server):
    return f"TCPIP0::{server.host}::{server.port}::SOCKET"


@pytest.fixture(scope="module")
def fgen_server():
    sim = Agilent33220ASim()
    server = TcpServer(sim)
    yield sim, server
    server.stop()


@pytest.fixture(scope="module")
def dmm_server():
    sim = Dmm34461ASim(source=lambda: 1.234, time_scale=0.01)
    server = TcpServer(sim)
    yield sim, server
    server.stop()


# --- PyMeasure Agilent33220A ------------------------------------------------------------------

@pytest.fixture(scope="module")
def pm_fgen(fgen_server):
    pytest.importorskip("pymeasure")
    from pymeasure.instruments.agilent import Agilent33220A

    sim, server = fgen_server
    with pytest.warns(FutureWarning):          # PyMeasure does not know that the 33220A is SCPI
        g = Agilent33220A(_resource(server), visa_library="@py", read_termination="\n",
                          write_termination="\n", timeout=2000)
    yield g, sim
    g.adapter.close()


def _no_errors(client, sim):
    assert client.check_errors() == []
    assert sim.queue == [] and sim.unknown == []


def test_pymeasure_33220a_id(pm_fgen):
    g, sim = pm_fgen
    assert g.id.startswith("Agilent Technologies,33220A")
    _no_errors(g, sim)


def test_pymeasure_33220a_shape(pm_fgen):
    g, sim = pm_fgen
    g.shape = "SQU"
    assert g.shape == "SQU" and sim.func == "SQU"
    g.shape = "SINUSOID"
    assert g.shape == "SIN"
    _no_errors(g, sim)


def test_pymeasure_33220a_frequency(pm_fgen):
    g, sim = pm_fgen
    g.frequency = 1234.5
    assert g.frequency == 1234.5 and sim.freq == 1234.5
    _no_errors(g, sim)


def test_pymeasure_33220a_amplitude_and_unit(pm_fgen):
    g, sim = pm_fgen
    g.amplitude_unit = "VPP"
    g.amplitude = 2.0
    assert g.amplitude == 2.0 and g.amplitude_unit == "VPP"
    g.amplitude_unit = "VRMS"
    assert g.amplitude == pytest.approx(2.0 / (2 * 2 ** 0.5))
    g.amplitude_unit = "VPP"
    _no_errors(g, sim)


def test_pymeasure_33220a_offset(pm_fgen):
    g, sim = pm_fgen
    g.offset = 0.5
    assert g.offset == 0.5 and sim.offset == 0.5
    _no_errors(g, sim)


def test_pymeasure_33220a_high_and_low_levels(pm_fgen):
    g, sim = pm_fgen
    g.offset = 0.0
    g.amplitude = 1.0
    g.voltage_high = 0.8
    g.voltage_low = -0.2
    assert g.voltage_high == pytest.approx(0.8) and g.voltage_low == pytest.approx(-0.2)
    assert g.amplitude == pytest.approx(1.0) and g.offset == pytest.approx(0.3)
    _no_errors(g, sim)


def test_pymeasure_33220a_output(pm_fgen):
    g, sim = pm_fgen
    g.output = True
    assert g.output is True and sim.output
    g.output = False
    assert g.output is False and not sim.output
    _no_errors(g, sim)


def test_pymeasure_33220a_burst(pm_fgen):
    g, sim = pm_fgen
    g.burst_state = True
    g.burst_mode = "TRIGGERED"
    g.burst_ncycles = 5
    assert g.burst_state is True and g.burst_mode == "TRIG" and g.burst_ncycles == 5
    _no_errors(g, sim)


def test_pymeasure_33220a_trigger_source(pm_fgen):
    g, sim = pm_fgen
    g.trigger_source = "BUS"
    assert g.trigger_source == "BUS"
    g.trigger_state = True
    assert g.trigger_state is True
    _no_errors(g, sim)


def test_pymeasure_33220a_trigger_and_wait(pm_fgen):
    g, sim = pm_fgen
    g.burst_state = True
    g.trigger_source = "BUS"
    before = sim.bursts
    g.trigger()                                  # *TRG;*WAI
    g.wait_for_trigger(timeout=2)                # *OPC?
    assert sim.bursts == before + 1
    _no_errors(g, sim)


def test_pymeasure_33220a_square_and_ramp_settings(pm_fgen):
    g, sim = pm_fgen
    g.square_dutycycle = 30
    g.ramp_symmetry = 25
    assert g.square_dutycycle == 30 and g.ramp_symmetry == 25
    _no_errors(g, sim)


def test_pymeasure_33220a_beeper_and_remote(pm_fgen):
    g, sim = pm_fgen
    g.beeper_state = False
    assert g.beeper_state is False
    g.beep()
    g.remote_local_state = "REMOTE"
    _no_errors(g, sim)


def test_pymeasure_33220a_refused_setting_shows_in_the_error_queue(pm_fgen):
    g, sim = pm_fgen
    g.write("VOLT 50")
    g.write("SWEep:STATe ON")                    # no sweep on the simulated 33220A
    errors = g.check_errors()
    assert [e[0] for e in errors] == [-222, -113]
    sim.unknown.clear()
    _no_errors(g, sim)


# --- PyMeasure HP34401A against the 34461A ------------------------------------------------------

@pytest.fixture(scope="module")
def pm_dmm(dmm_server):
    pytest.importorskip("pymeasure")
    from pymeasure.instruments.hp import HP34401A

    sim, server = dmm_server
    sim.reset()
    with pytest.warns(FutureWarning):
        m = HP34401A(_resource(server), visa_library="@py", read_termination="\n",
                     write_termination="\n", timeout=2000)
    yield m, sim
    m.adapter.close()


def test_pymeasure_dmm_id(pm_dmm):
    m, sim = pm_dmm
    assert "34461A" in m.id
    _no_errors(m, sim)


def test_pymeasure_dmm_function(pm_dmm):
    m, sim = pm_dmm
    assert m.function_ == "DCV"
    m.function_ = "DCV"
    _no_errors(m, sim)


def test_pymeasure_dmm_nplc(pm_dmm):
    m, sim = pm_dmm
    m.nplc = 1
    assert m.nplc == 1.0 and sim.nplc == 1.0
    m.nplc = "MAX"
    assert m.nplc == 100.0
    m.nplc = 10
    _no_errors(m, sim)


def test_pymeasure_dmm_range_and_autorange(pm_dmm):
    m, sim = pm_dmm
    m.range_ = 1
    assert m.range_ == 1.0 and m.autorange is False
    m.autorange = True
    assert m.autorange is True
    _no_errors(m, sim)


def test_pymeasure_dmm_resolution(pm_dmm):
    m, sim = pm_dmm
    m.range_ = 10
    m.resolution = 3e-5
    assert m.resolution == pytest.approx(3e-5) and sim.nplc == 1.0
    _no_errors(m, sim)


def test_pymeasure_dmm_reading(pm_dmm):
    m, sim = pm_dmm
    assert m.reading == pytest.approx(1.234, abs=1e-3)
    _no_errors(m, sim)


def test_pymeasure_dmm_counts_and_fetch(pm_dmm):
    m, sim = pm_dmm
    m.sample_count = 3
    m.trigger_count = 2
    assert m.sample_count == 3 and m.trigger_count == 2
    m.init_trigger()
    assert m.stored_reading == pytest.approx([1.234] * 6, abs=1e-3)
    assert m.stored_readings_count == 6
    m.sample_count = 1
    m.trigger_count = 1
    _no_errors(m, sim)


def test_pymeasure_dmm_trigger_source_and_delay(pm_dmm):
    m, sim = pm_dmm
    assert m.trigger_source == "IMM"
    m.trigger_delay = 0.5
    assert m.trigger_delay == 0.5
    m.trigger_auto_delay_enabled = True
    assert m.trigger_auto_delay_enabled is True
    _no_errors(m, sim)


def test_pymeasure_dmm_display(pm_dmm):
    m, sim = pm_dmm
    m.displayed_text = "capillab"
    assert m.displayed_text == "capillab"
    m.display_enabled = True
    assert m.display_enabled is True
    _no_errors(m, sim)


def test_pymeasure_dmm_version_and_self_test(pm_dmm):
    m, sim = pm_dmm
    assert m.scpi_version == 1994.0
    assert m.self_test_result == 0
    assert m.terminals_used == "FRONT"
    _no_errors(m, sim)


# --- QCoDeS Keysight34461A -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def qc_dmm(dmm_server):
    pytest.importorskip("qcodes")
    from qcodes.instrument_drivers.Keysight import Keysight34461A

    sim, server = dmm_server
    sim.reset()
    dmm = Keysight34461A("capillab_dmm", _resource(server), visalib="@py", timeout=2)   # the stock constructor
    yield dmm, sim
    dmm.close()


def _qc_no_errors(dmm, sim):
    assert dmm.ask("SYST:ERR?") == '+0,"No error"'
    assert sim.queue == [] and sim.unknown == []


def test_qcodes_34461a_constructor(qc_dmm):
    dmm, sim = qc_dmm
    assert dmm.model == "34461A" and dmm.IDN()["vendor"] == "Keysight Technologies"
    assert dmm.NPLC_list == [0.02, 0.2, 1, 10, 100]
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_volt(qc_dmm):
    dmm, sim = qc_dmm
    assert dmm.volt() == pytest.approx(1.234, abs=1e-3)
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_nplc(qc_dmm):
    dmm, sim = qc_dmm
    dmm.NPLC(1)                                  # NPLC, then resolution? as QCoDeS follows up
    assert dmm.NPLC() == 1.0 and sim.nplc == 1.0
    assert dmm.resolution() == pytest.approx(dmm.range() * 3e-6)
    dmm.NPLC(10)
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_range(qc_dmm):
    dmm, sim = qc_dmm
    dmm.range(1)
    assert dmm.range() == 1.0 and dmm.autorange() == "OFF"
    dmm.range(10)
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_autorange(qc_dmm):
    dmm, sim = qc_dmm
    dmm.autorange("ON")
    assert dmm.autorange() == "ON"
    dmm.autorange_once()
    assert dmm.autorange() == "OFF" and dmm.range() == 10.0
    dmm.autorange("ON")
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_resolution(qc_dmm):
    dmm, sim = qc_dmm
    dmm.range(10)
    dmm.resolution(1e-4)                         # 10 V x 10 ppm: NPLC 0.2
    assert dmm.NPLC() == 0.2
    dmm.NPLC(10)
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_autozero(qc_dmm):
    dmm, sim = qc_dmm
    dmm.autozero("OFF")
    assert dmm.autozero() == "OFF"
    dmm.autozero("ON")
    assert dmm.autozero() == "ON"
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_line_frequency_and_function(qc_dmm):
    dmm, sim = qc_dmm
    assert dmm.line_frequency() == 50
    assert dmm.sense_function() == "DC Voltage"
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_trigger_and_sample(qc_dmm):
    dmm, sim = qc_dmm
    assert dmm.trigger.source() == "IMM"
    dmm.trigger.count(2)
    dmm.sample.count(3)
    assert dmm.trigger.count() == 2 and dmm.sample.count() == 3
    dmm.init_measurement()
    assert list(dmm.fetch()) == pytest.approx([1.234] * 6, abs=1e-3)
    dmm.trigger.count(1)
    dmm.sample.count(1)
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_display(qc_dmm):
    dmm, sim = qc_dmm
    dmm.display.text("capillab")
    assert dmm.display.text() == "capillab"
    dmm.display.clear()
    _qc_no_errors(dmm, sim)


def test_qcodes_34461a_reset(qc_dmm):
    dmm, sim = qc_dmm
    dmm.write("*RST")
    assert dmm.ask("*OPC?") == "1"
    assert dmm.NPLC() == 10.0 and dmm.autorange() == "ON"
    _qc_no_errors(dmm, sim)


# --- PyMeasure Agilent33500 (capillab's agilent-33500 driver is served by the same simulator) -----

@pytest.fixture(scope="module")
def pm_33500(fgen_server):
    pytest.importorskip("pymeasure")
    from pymeasure.instruments.agilent import Agilent33500

    sim, server = fgen_server
    sim.reset()
    g = Agilent33500(_resource(server), visa_library="@py", read_termination="\n",
                     write_termination="\n", timeout=2000)
    yield g, sim
    g.adapter.close()


@pytest.mark.parametrize("name,value,expected", [
    ("shape", "SQU", "SQU"), ("frequency", 1500.0, 1500.0), ("amplitude", 1.0, 1.0),
    ("offset", 0.2, 0.2), ("output", True, True), ("burst_state", True, True),
    ("burst_mode", "TRIGGERED", "TRIG"), ("burst_ncycles", 3, 3), ("trigger_source", "BUS", "BUS"),
])
def test_pymeasure_33500(pm_33500, name, value, expected):
    g, sim = pm_33500
    setattr(g, name, value)
    assert getattr(g, name) == expected
    _no_errors(g, sim)


# --- QCoDeS 33xxx ---------------------------------------------------------------------------------

@pytest.mark.xfail(raises=KeyError, strict=True,
                   reason="QCoDeS' Keysight33xxx model tables (channels, max frequency) have no 33220A: "
                          "the client, not the simulator, stops at no_of_channels['33220A']")
def test_qcodes_33xxx_does_not_know_the_33220a(fgen_server):
    pytest.importorskip("qcodes")
    from qcodes.instrument_drivers.Keysight import Keysight33210A

    sim, server = fgen_server
    try:
        Keysight33210A("capillab_fgen", _resource(server), visalib="@py", timeout=2)
    finally:
        assert sim.unknown == []             # it stopped on its own table, not on a refused command
