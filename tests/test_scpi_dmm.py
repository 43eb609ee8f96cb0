"""Keysight 34461A DMM (issue 12 item 10): read_many configures NPLC, autozero and the counts and
fetches in one READ?, with a timeout derived from NPLC x count; the simulator models the reading
time from NPLC, the line frequency and autozero.

Source for every transcript here: Keysight/Agilent Truevolt Series DMM Operating and Service
Guide (34460A/34461A), SCPI reference: CONFigure:VOLTage:DC, [SENSe:]VOLTage[:DC]:NPLC
{0.02|0.2|1|10|100} (default 10, p. 195 for the current twin), [SENSe:]VOLTage[:DC]:ZERO:AUTO
{OFF|ON|ONCE} (p. 223), SAMPle:COUNt, TRIGger:COUNt (reading memory 10,000 on the 34461A),
INITiate, FETCh?, READ?, SYSTem:ERRor?.
"""
import time

import numpy as np
import pytest
from transcript import ScriptedTransport

from capillab.drivers.errors import (
    CommandRejected,
    InstrumentTimeout,
    LimitError,
    OutOfRange,
    ProtocolError,
)
from capillab.drivers.transport import open_transport
from capillab.drivers.voltage_input import ScpiDmm
from capillab.simulators.scpi_sim import Dmm34461ASim
from capillab.simulators.server import TcpServer

NOERR = (b"SYST:ERR?\n", b'+0,"No error"\n')


def setup(nplc: bytes, zero: bytes, count: bytes):
    return [(b"CONF:VOLT:DC AUTO\n", b""), NOERR, (b"VOLT:DC:NPLC " + nplc + b"\n", b""), NOERR,
            (b"VOLT:DC:ZERO:AUTO " + zero + b"\n", b""), NOERR, (b"TRIG:COUN 1\n", b""), NOERR,
            (b"SAMP:COUN " + count + b"\n", b""), NOERR]


class TimeoutSpy(ScriptedTransport):
    """Records the transport timeout in force when each command is written."""

    def __init__(self, steps):
        super().__init__(steps)
        self.idle_timeout = 0.1
        self.seen = []

    def write(self, data):
        self.seen.append((data, self.timeout, self.idle_timeout))
        super().write(data)


def test_read_many_configures_nplc_autozero_and_counts_then_fetches_in_one_go():
    """Truevolt guide: CONF:VOLT:DC, VOLT:DC:NPLC, VOLT:DC:ZERO:AUTO, TRIG:COUN, SAMP:COUN, READ?
    (= INIT + FETC?); each setting checked with SYST:ERR?."""
    with TimeoutSpy(setup(b"1", b"OFF", b"3") + [
         (b"READ?\n", b"+1.00000000E+00,+1.10000000E+00,+1.20000000E+00\n"),
         (b"READ?\n", b"+2.00000000E+00,+2.10000000E+00,+2.20000000E+00\n"),   # settings kept
     ] + setup(b"10", b"ON", b"2") + [(b"READ?\n", b"-1.00000000E-03,+1.00000000E-03\n")]) as t:
        d = ScpiDmm(t, nplc=1, autozero=False)
        assert d.read_many(3) == pytest.approx([1.0, 1.1, 1.2])
        assert d.read_many(3) == pytest.approx([2.0, 2.1, 2.2])
        assert d.read_many(2, nplc=10, autozero=True) == pytest.approx([-1e-3, 1e-3])
    reads = [(timeout, idle) for data, timeout, idle in t.seen if data == b"READ?\n"]
    # 1 PLC at 50 Hz without autozero: 25 ms per reading; 10 PLC with autozero: 405 ms
    assert reads[0][0] == pytest.approx(1.5 * 3 * (1 / 50 + 5e-3) + 1.0)
    assert reads[2][0] == pytest.approx(1.5 * 2 * (2 * 10 / 50 + 5e-3) + 1.0)
    assert reads[2][1] == reads[2][0]                 # the idle limit is lifted too: no byte for 0.8 s
    assert t.timeout == 0.1 and t.idle_timeout == 0.1  # restored


def test_three_readings_at_the_defaults_need_more_than_one_second():
    """Truevolt guide: NPLC default 10, autozero default ON (a zero after each reading, p. 223):
    0.2 s + 0.2 s per reading at 50 Hz, so 3 readings overrun a fixed 1 s deadline."""
    d = ScpiDmm(ScriptedTransport([]))
    assert d.reading_time() == pytest.approx(0.405)
    assert d.reading_time(nplc=10, autozero=True) * 3 > 1.0
    assert d.timeout_for(3) > 3 * 0.4
    assert ScpiDmm(ScriptedTransport([]), line_frequency=60.0).reading_time() == pytest.approx(20 / 60 + 5e-3)


def test_static_read_sets_a_count_of_one():
    with ScriptedTransport(setup(b"0.2", b"ON", b"1")[:6] + [(b"READ?\n", b"+5.00000000E-01\n")]) as t:
        d = ScpiDmm(t, nplc=0.2)
        assert d.read()[0] == 0.5


@pytest.mark.parametrize("reply, error", [
    (b"NAN\n", ProtocolError), (b"+9.91000000E+37\n", OutOfRange), (b"garbage\n", ProtocolError),
    (b"+1.0E+00,+2.0E+00\n", ProtocolError),                       # two readings for one asked
])
def test_bad_readings_are_errors_not_values(reply, error):
    with ScriptedTransport(setup(b"1", b"ON", b"1")[:6] + [(b"READ?\n", reply)]) as t:
        with pytest.raises(error) as exc:
            ScpiDmm(t, nplc=1).read()
        assert "dmm" in str(exc.value) and "READ?" in str(exc.value)


def test_bad_settings_are_refused_before_sending():
    with ScriptedTransport([]) as t:
        with pytest.raises(LimitError, match="NPLC 5"):
            ScpiDmm(t, nplc=5)
        d = ScpiDmm(t)
        with pytest.raises(LimitError, match="NPLC 0.5"):
            d.read_many(3, nplc=0.5)
        for n in (0, 10_001, 2.5):
            with pytest.raises(LimitError, match="readings"):
                d.read_many(n)


def test_instrument_error_on_a_setting_names_command_and_reply():
    with ScriptedTransport([(b"CONF:VOLT:DC AUTO\n", b""), NOERR, (b"VOLT:DC:NPLC 1\n", b""),
                            (b"SYST:ERR?\n", b'-222,"Data out of range"\n')]) as t:
        with pytest.raises(CommandRejected) as exc:
            ScpiDmm(t, nplc=1).read_many(2)
        assert exc.value.code == -222 and b"VOLT:DC:NPLC 1" in exc.value.command


# --- simulator: the reference's timing, independently of the driver ---------------------------

def sim_query(sim, text):
    return sim.feed(text.encode() + b"\n").decode().strip()


def test_simulator_reading_time_follows_nplc_line_frequency_and_autozero():
    """Truevolt guide p. 223 (ZERO:AUTO ON: a zero measurement follows each reading; OFF: one new
    zero after a change of integration time; ONCE: one zero, then OFF)."""
    sim = Dmm34461ASim(line_frequency=60.0, time_scale=0.0)
    sim_query(sim, "CONF:VOLT:DC")
    sim_query(sim, "SAMP:COUN 6")
    sim_query(sim, "READ?")
    assert sim.last_duration == pytest.approx(6 * 2 * 10 / 60)          # defaults: 10 PLC, autozero ON
    sim_query(sim, "SENS:VOLT:DC:NPLC 1")
    sim_query(sim, "VOLT:ZERO:AUTO OFF")
    sim_query(sim, "READ?")
    assert sim.last_duration == pytest.approx(6 / 60 + 1 / 60)           # one new zero after the change
    sim_query(sim, "READ?")
    assert sim.last_duration == pytest.approx(6 / 60)
    sim_query(sim, "VOLT:DC:ZERO:AUTO ONCE")
    sim_query(sim, "VOLT:DC:NPLC 0.02")
    sim_query(sim, "READ?")
    assert sim.last_duration == pytest.approx(6 * 0.02 / 60 + 1 / 60)    # the ONCE zero at 1 PLC
    assert sim_query(sim, "VOLT:DC:ZERO:AUTO?") == "0"
    sim_query(sim, "VOLT:DC:NPLC 0.5")                                    # rounds up to 1
    assert float(sim_query(sim, "VOLT:DC:NPLC?")) == 1.0
    sim_query(sim, "VOLT:DC:NPLC 1000")
    assert sim_query(sim, "SYST:ERR?") == '-222,"Data out of range"'
    sim_query(sim, "CONF:VOLT:DC 10")                                      # back to the defaults
    assert float(sim_query(sim, "VOLT:DC:NPLC?")) == 10.0 and sim_query(sim, "SAMP:COUN?") == "+1"


def test_simulator_init_fetch_memory_and_stale_data():
    sim = Dmm34461ASim(source=lambda: 0.25, time_scale=0.0)
    assert sim_query(sim, "FETC?") == ""
    assert sim_query(sim, "SYST:ERR?") == '-230,"Data corrupt or stale"'
    sim_query(sim, "VOLT:DC:NPLC 0.02")
    sim_query(sim, "SAMP:COUN 4000")
    sim_query(sim, "TRIG:COUN 3")
    sim_query(sim, "INIT")
    values = sim_query(sim, "FETC?").split(",")
    assert len(values) == 10_000                         # 12,000 readings, the memory keeps 10,000
    assert np.allclose([float(v) for v in values], 0.25, atol=1e-4)


def test_round_trip_default_readings_within_the_derived_timeout():
    """At the defaults the simulated 34461A takes 0.8 s for 2 readings (real time): a fixed
    0.5 s read times out, the driver's derived timeout (on a link with the same fixed 0.5 s)
    does not."""
    sim = Dmm34461ASim(source=lambda: 1.25)
    server = TcpServer(sim)
    fixed = 0.5
    try:
        raw = open_transport(server.url, name="raw", timeout=fixed)
        raw.write(b"SAMP:COUN 2\nREAD?\n")
        with pytest.raises(InstrumentTimeout):
            raw.read_until(b"\n")
        raw.close()
        assert sim.last_duration == pytest.approx(0.8)
        while time.monotonic() < sim.done_at:             # let the simulator finish that READ?
            time.sleep(0.01)
        d = ScpiDmm(open_transport(server.url, name="dmm", timeout=fixed))
        d.configure()
        t0 = time.monotonic()
        values = d.read_many(2)
        elapsed = time.monotonic() - t0
        assert sim.last_duration == pytest.approx(0.8)
        assert 0.75 < elapsed < 1.6
        assert np.all(np.abs(values - 1.25) < 1e-4)
        d.close()
    finally:
        server.stop()


def test_round_trip_fast_settings_and_errors():
    sim = Dmm34461ASim(source=lambda: -0.5, line_frequency=60.0)
    server = TcpServer(sim)
    try:
        d = ScpiDmm(open_transport(server.url, name="dmm"), nplc=0.2, autozero=False)
        values = d.read_many(20)
        assert len(values) == 20 and np.all(np.abs(values + 0.5) < 1e-4)
        assert sim.nplc == 0.2 and sim.autozero == "OFF" and sim.count == 20 and sim.trig_count == 1
        assert d.read()[0] == pytest.approx(-0.5, abs=1e-4) and sim.count == 1
        assert "34461A" in d.identity()["idn"]
        d.close()
    finally:
        server.stop()
