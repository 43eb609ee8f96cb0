"""``capillab sim serve vaisala-hmt330`` / ``alicat-mc``: each simulated humidity instrument
served alone (pty and tcp, as ``SimulatedBench.start`` serves it for the command line) and
reached through its driver and through raw bytes.

References (as in tests/test_humidity_transcript.py): Vaisala HMT310 User's Guide M210619EN-E,
p. 40, Table 6 (``SEND`` one reading, ``R`` continuous output at ``INTV``, ``S`` stop); HMT330
User's Guide M210566EN-K, p. 102, Table 27 (``FORM`` answers ``OK``, ``FORM /`` the default);
Alicat MC-Series manual p. 36 ("Polling Mode": only the unit with that ID answers ``<id><CR>``),
p. 43 (``<id>S<setpoint>``); Alicat IM manual p. 10 ("Data Format")."""
import contextlib
import io
import time
from argparse import Namespace

import pytest

from capillab.daq.sim_cli import cmd_sim
from capillab.drivers.alicat import AlicatMFC
from capillab.drivers.errors import InstrumentTimeout
from capillab.drivers.transport import open_transport
from capillab.drivers.vaisala_hmt import VaisalaHMT
from capillab.simulators.bench import SimulatedBench

SLPM = 1e-3 / 60.0


@pytest.fixture
def served():
    benches = []

    def serve(name, listen=None):
        bench = SimulatedBench.start(name, listen=listen)
        benches.append(bench)
        return bench, bench.config["instruments"][name]
    yield serve
    for b in benches:
        b.stop()


def test_sim_list_names_the_humidity_instruments():
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cmd_sim(Namespace(sim_command="list")) == 0
    names = [line.split()[0] for line in out.getvalue().splitlines()]
    assert "vaisala-hmt330" in names and "alicat-mc" in names


@pytest.mark.parametrize("listen", [None, "tcp://127.0.0.1:0"])
def test_hmt330_served_alone_send_form_and_continuous_output(served, listen):
    """SEND through the driver; FORM / restores the default format (raw); R streams lines at
    INTV through the server's unprompted-output hook, over a pty and over tcp, and S stops it."""
    bench, cfg = served("vaisala-hmt330", listen)
    assert cfg["driver"] == "vaisala-hmt330"
    assert cfg["url"].startswith("serial+socket://" if listen else "serial://")
    link = open_transport(cfg["url"], name="hmt", timeout=1.0)
    try:
        h = VaisalaHMT(link, name="hmt")
        rh, temp = h.read_humidity()
        box = bench.world.box
        assert rh == pytest.approx(box.humidity(), abs=0.01) and temp == pytest.approx(box.temperature(), abs=0.05)
        link.write(b"INTV 0 S\r")
        assert b"Output intrv." in link.read_until(b"\n")            # 0 s: the simulator's 50 ms floor
        t0 = time.monotonic()
        out = h.stream(3)                                            # R ... S
        assert len(out) == 3 and all(abs(x[0] - rh) < 0.01 for x in out)
        assert time.monotonic() - t0 > 0.08                          # 3 lines at 50 ms: R's first is at once
        link.write(b"FORM /\r")
        assert link.read_until(b"\n").strip() == b"OK"
        link.write(b"SEND\r")
        assert link.read_until(b"\n").startswith(b"RH=")            # the default format's first field
        link.write(b"BOGUS\r")
        assert b"Unknown command" in link.read_until(b"\n")
    finally:
        link.close()
    assert bench.instrument.running is False


@pytest.mark.parametrize("listen", [None, "tcp://127.0.0.1:0"])
def test_alicat_served_alone_polling_by_unit_id_and_setpoint(served, listen):
    """The driver sets a setpoint and polls unit A; the box's wet line takes the flow; a poll
    for unit B is not answered (one unit on the line)."""
    bench, cfg = served("alicat-mc", listen)
    assert cfg["driver"] == "alicat-mc" and cfg["unit_id"] == "A"
    link = open_transport(cfg["url"], name="mfc", timeout=0.5)
    try:
        m = AlicatMFC(link, "A", name="mfc", full_scale=cfg["full_scale"])
        assert m.firmware.startswith("A ")
        m.set_flow(0.4 * SLPM)
        assert m.setpoint() == pytest.approx(0.4 * SLPM, rel=1e-3)
        assert bench.world.box.flows["wet"] == pytest.approx(0.4 * SLPM, rel=1e-3)
        time.sleep(0.3)                                              # the 50 ms valve lag, six times
        assert m.flow() == pytest.approx(0.4 * SLPM, rel=0.02)
        other = AlicatMFC.__new__(AlicatMFC)
        other.t, other.id, other.name = link, "B", "mfc-b"
        link.timeout = 0.1                   # unit A answers in milliseconds; B never does
        with pytest.raises(InstrumentTimeout):
            other._line("")
    finally:
        link.close()


def test_unknown_instrument_is_refused():
    from capillab.daq.errors import ConfigError

    with pytest.raises(ConfigError):
        cmd_sim(Namespace(sim_command="serve", name="vaisala-hmt999", listen=None, fault=None, faults_file=None))


def test_faults_reach_the_humidity_drivers_as_protocol_errors():
    """``sim serve NAME --fault nan``: the number in the reply becomes ``nan``; both drivers
    raise a ProtocolError naming the command, never a value (PREAMBLE: NaN is a ProtocolError)."""
    from capillab.drivers.errors import ProtocolError

    bench = SimulatedBench.start("vaisala-hmt330", faults={"vaisala-hmt330": "nan"})
    link = open_transport(bench.config["instruments"]["vaisala-hmt330"]["url"], name="hmt", timeout=1.0)
    try:
        h = VaisalaHMT(link, name="hmt")
        with pytest.raises(ProtocolError, match="SEND"):
            h.read_humidity()
    finally:
        link.close()
        bench.stop()
    assert bench.faults["vaisala-hmt330"].has_fired("nan")
    bench = SimulatedBench.start("alicat-mc", faults={"alicat-mc": "nan@after=1"})
    link = open_transport(bench.config["instruments"]["alicat-mc"]["url"], name="mfc", timeout=1.0)
    try:
        m = AlicatMFC(link, "A", name="mfc", full_scale=SLPM)           # VE: the first reply, untouched
        with pytest.raises(ProtocolError, match="mfc"):
            m.flow()
    finally:
        link.close()
        bench.stop()
