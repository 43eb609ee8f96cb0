"""The GCS 2.0 driver against the simulated C-863 and E-709 over real TCP: daisy chains,
controller-side soft limits, confirmed stops, the wave generator, faults on the wire.

Sources: C-863 manual MS249E section 8.3 (daisy chain); PIPython (PI-PhysikInstrumente/
PIPython, pipython-2.13.0.2) gcsbasecommands NLM/PLM/STP, gcs2commands StopAll (#24),
pitools getservotime (SPA? 1 0x0E000200), samples/advanced/wavegenerator_circle.py (move to
the start position before WGO); issue 11 (faults) and issue 12 items 7 and 8.
"""
import threading
import time

import pytest

from capillab.drivers.errors import CommandRejected, InstrumentError, LimitError, ProtocolError
from capillab.drivers.pi_gcs import PIGCS2
from capillab.drivers.transport import open_transport
from capillab.simulators.kinematics import Axis
from capillab.simulators.pi_sim import DaisyChainSim, PIGCSSim
from capillab.simulators.server import TcpServer


class Clock:
    """The smallest world a GCS simulator needs: a time that advances."""

    def __init__(self):
        self.t0 = time.monotonic()
        self.t = 0.0
        self.lock = threading.Lock()

    def advance(self):
        self.t = time.monotonic() - self.t0


def c863(address=1, position=5e-3):
    return PIGCSSim(Clock(), Axis(position, 2e-3, 20e-3, 0.0, 25e-3, referenced=True),
                    "C-863", address=address)


def e709():
    return PIGCSSim(Clock(), Axis(0.0, 100e-6, 10.0, 0.0, 200e-6), "E-709")


class Faulty:
    """Between the server and a simulator: drop or rewrite replies on demand."""

    def __init__(self, inner):
        self.inner = inner
        self.drop = 0                 # drop the next N replies
        self.silent = False           # drop every reply from now on
        self.rewrite = None           # (old bytes, new bytes) for the next reply containing old

    def feed(self, data):
        out = self.inner.feed(data)
        if not out:
            return out
        if self.silent:
            return b""
        if self.drop:
            self.drop -= 1
            return b""
        if self.rewrite and self.rewrite[0] in out:
            out, self.rewrite = out.replace(*self.rewrite), None
        return out


@pytest.fixture
def served():
    servers, drivers = [], []

    def serve(instrument, timeout=0.3, **kw):
        server = TcpServer(instrument)
        servers.append(server)
        transport = open_transport(server.url, "pi", timeout=timeout)
        d = PIGCS2(transport, **kw)
        drivers.append(d)
        return d

    yield serve
    for d in drivers:
        d.close()
    for s in servers:
        s.stop()


def test_daisy_chain_two_controllers_on_one_link(served):
    """MS249E 8.3: each line carries its target; only that controller answers, with
    '0 <addr> '; single-character commands are addressed too."""
    a, b = c863(1, 5e-3), c863(2, 7e-3)
    first = served(DaisyChainSim([a, b]), name="c863-1", address=1)
    second = PIGCS2(first.t, name="c863-2", model="C-863", address=2)
    assert first.axis == second.axis == "1"
    assert first.position() == pytest.approx(5e-3) and second.position() == pytest.approx(7e-3)
    second.move_to(9e-3)
    assert second.moving_mask() == 1 and first.moving_mask() == 0
    assert second.ready() is False and first.ready() is True
    second.emergency_stop()
    time.sleep(0.02)
    assert second.moving_mask() == 0
    assert b.axis.target() < 9e-3 and a.axis.target() == pytest.approx(5e-3)
    assert second.error() == 10 and first.error() == 0
    assert first.help()[0].startswith("The following")


def test_daisy_chain_unaddressed_lines_are_ignored():
    """On a chain an unaddressed line reaches no controller (DaisyChainSim)."""
    chain = DaisyChainSim([c863(1), c863(2)])
    assert chain.feed(b"POS? 1\n") == b"" and chain.feed(b"\x05") == b""
    assert chain.feed(b"2 POS? 1\n").startswith(b"0 2 1=")
    assert chain.feed(b"1 0 \x05\n") == b"0 1 0\n"
    with pytest.raises(ValueError):
        DaisyChainSim([c863(1), c863(1)])


def test_controller_soft_limits_clamp_and_restore(served):
    """NLM/PLM (PIPython gcsbasecommands): the controller itself refuses targets outside
    them (error 7), so a lost link cannot carry the stage past the approach limit."""
    sim = c863()
    d = served(sim, model="C-863", axis="1")
    saved = d.travel_limits()
    assert saved == pytest.approx((0.0, 25e-3))
    d.set_travel_limits(4e-3, 6e-3)
    assert d.travel_limits() == pytest.approx((4e-3, 6e-3)) and sim.soft == pytest.approx([4e-3, 6e-3])
    with pytest.raises(LimitError):
        d.move_to(7e-3)                                  # refused by the driver
    with pytest.raises(CommandRejected) as exc:
        d.send("MOV 1 7.0")                              # and by the controller
    assert exc.value.code == 7
    with pytest.raises(CommandRejected) as exc:
        d.send("MVR 1 -2.0")
    assert exc.value.code == 7
    d.move_to(5.5e-3)
    d.set_travel_limits(10e-3, 20e-3)                    # above the current PLM: no crossing
    d.set_travel_limits(*saved)
    assert d.travel_limits() == pytest.approx(saved)
    with pytest.raises(CommandRejected) as exc:
        d.send("NLM 1 30")                               # outside the travel range
    assert exc.value.code == 27


def test_stop_is_confirmed_and_nothing_moves(served):
    """STP sets error 10 and #5 then reads 0 (PIPython gcsbasecommands STP)."""
    sim = c863()
    d = served(sim, model="C-863", axis="1")
    d.move_to(15e-3)
    time.sleep(0.05)
    d.stop()
    t = sim._t()
    assert not sim.axis.moving(t) and sim.axis.position(t) < 15e-3
    assert d.error() == 0                                 # the 10 was read by stop()


def test_stop_over_a_dead_link_sends_the_emergency_stop_and_raises(served):
    """Issue 11: a stop without reply is not a result; #24 goes out anyway and is obeyed."""
    sim = c863()
    faulty = Faulty(sim)
    d = served(faulty, model="C-863", axis="1", timeout=0.15)
    d.move_to(20e-3)
    faulty.silent = True
    with pytest.raises(InstrumentError, match="stop not confirmed"):
        d.stop()
    time.sleep(0.02)
    assert not sim.axis.moving(sim._t()) and sim.axis.target() < 20e-3


def test_idempotent_query_survives_one_lost_reply(served):
    """Issue 11 item 3: POS? is repeated once after a timeout (input flushed first)."""
    sim = c863()
    faulty = Faulty(sim)
    d = served(faulty, model="C-863", axis="1", timeout=0.15)
    faulty.drop = 1
    assert d.position() == pytest.approx(5e-3)
    faulty.drop = 1
    with pytest.raises(InstrumentError):
        d.servo(True)                                     # a setter's ERR? is never repeated


@pytest.mark.parametrize("bad", [b"nan", b"inf", b"5.0.0"])
def test_garbled_position_on_the_wire_is_a_protocol_error(served, bad):
    """Issue 11: a NaN or garbled reply is a ProtocolError naming the instrument and command."""
    faulty = Faulty(c863())
    d = served(faulty, name="c863", model="C-863", axis="1")
    faulty.rewrite = (b"1=5.0000000", b"1=" + bad)
    with pytest.raises(ProtocolError) as exc:
        d.position()
    assert "c863" in str(exc.value) and "POS? 1" in str(exc.value)


def test_wave_generator_reads_servo_cycle_and_starts_without_a_step(served):
    """getservotime (SPA? 1 0x0E000200) gives the clock; the axis is moved to the wave's
    first point before WGO (wavegenerator_circle.py), so the wave starts without a step."""
    sim = e709()
    sim.servo_cycle = 20e-6                      # not the old assumed 50 us: it must be read
    d = served(sim, model="E-709")
    d.set_velocity(1e-3)                         # to the wave's first point (95 um) in 0.1 s
    plan = d.wave_sine(50.0, 10e-6, 100e-6, cycles=0)
    assert plan["servo_cycle"] == pytest.approx(20e-6) and plan["points"] == 1000
    assert sim.last_wave_step is not None and sim.last_wave_step < 1e-9
    assert d.wave_running() and d.moving_mask() == 1
    pos = [d.position() for _ in range(200)]
    assert max(pos) - min(pos) == pytest.approx(10e-6, rel=0.1)
    d.stop()                                     # STP ends the wave too
    assert not d.wave_running()


def test_unknown_parameter_is_not_a_servo_cycle(served):
    """A controller that does not know 0x0E000200 (GCS error 54 'unknown parameter',
    PIPython gcserror) gives no cycle: the wave is refused, not started on a guess."""
    sim = e709()
    d = served(sim, model="E-709", timeout=0.1)
    sim.servo_cycle = None

    original = sim._spa

    def unknown(args):
        sim._set_error(54)

    sim._spa = unknown
    with pytest.raises(InstrumentError):
        d.wave_sine(20.0, 10e-6, 100e-6)
    assert not sim.wave_gen["running"] and d.error() == 54
    sim._spa = original
