"""The Numato USB relay module on the gas supply's normally-closed valve: the driver against the
bytes of Numato's references (a command ends with CR; the module echoes it, then its answer line,
then the prompt ``>``: Numato Lab sample code "adcread.py" slices ``adc read 0\\r\\n<value>\\r\\n>``;
clssn/numato-gpio's mocked module answers ``id get\\r`` with ``id get\\r\\n00004711\\r\\n>``),
the driver against the simulator on a pty, the simulator's valve against the humidity box's
flows, the bench check of ``supply_valve``, and the stop report of a controller behind a valve."""
import math

import pytest

from capillab.daq.bench import check_bench
from capillab.daq.engine import stop_report
from capillab.daq.errors import ConfigError
from capillab.daq.instruments import StopResult
from capillab.drivers.errors import CommandRejected, InstrumentTimeout, ProtocolError, StaleReply
from capillab.drivers.interfaces import Stoppable, Valve
from capillab.drivers.numato_relay import NumatoRelay
from tests.transcript import TIMEOUT, ScriptedTransport

CONNECT = [(b"ver\r", b"ver\r\n00000008\r\n>"), (b"id get\r", b"id get\r\n00000000\r\n>")]


def relay(steps, channel=0):
    t = ScriptedTransport(CONNECT + steps, name="gas_valve")
    return NumatoRelay(t, channel, name="gas_valve"), t


def test_connect_reads_version_and_id_and_the_valve_is_a_stoppable_valve():
    with ScriptedTransport(CONNECT, name="gas_valve") as t:
        valve = NumatoRelay(t, 0, name="gas_valve")
        assert valve.identity()["firmware"] == "00000008" and valve.identity()["module_id"] == "00000000"
        assert isinstance(valve, Valve) and isinstance(valve, Stoppable)


def test_open_and_close_are_confirmed_by_relay_read():
    valve, t = relay([(b"relay on 0\r", b"relay on 0\r\n>"), (b"relay read 0\r", b"relay read 0\r\non\r\n>"),
                      (b"relay off 0\r", b"relay off 0\r\n>"), (b"relay read 0\r", b"relay read 0\r\noff\r\n>")])
    with t:
        valve.open_valve()
        valve.close_valve()


def test_relays_past_nine_are_letters():
    """The 16 and 32 relay modules name relays 10-31 A..V."""
    valve, t = relay([(b"relay read A\r", b"relay read A\r\noff\r\n>")], channel=10)
    with t:
        assert valve.is_open() is False


def test_stop_flushes_releases_the_relay_and_reads_it_off():
    valve, t = relay([(b"relay off 0\r", b"relay off 0\r\n>"), (b"relay read 0\r", b"relay read 0\r\noff\r\n>")])
    with t:
        t._pending = b"relay read 0\r\non\r\n>"        # a late reply left on the link: the stop flushes it
        valve.stop()


def test_stop_not_confirmed_when_the_relay_still_reads_on():
    valve, t = relay([(b"relay off 0\r", b"relay off 0\r\n>"), (b"relay read 0\r", b"relay read 0\r\non\r\n>")])
    with t, pytest.raises(CommandRejected, match="valve not closed"):
        valve.stop()


def test_an_answer_to_a_switch_is_a_protocol_error():
    valve, t = relay([(b"relay on 0\r", b"relay on 0\r\nerror\r\n>")])
    with t, pytest.raises(ProtocolError, match="expected 0 answer line"):
        valve.open_valve()


def test_open_refused_when_the_relay_reads_off():
    valve, t = relay([(b"relay on 0\r", b"relay on 0\r\n>"), (b"relay read 0\r", b"relay read 0\r\noff\r\n>")])
    with t, pytest.raises(CommandRejected, match="valve not opened"):
        valve.open_valve()


@pytest.mark.parametrize("reply, match", [
    (b"relay read 0>", "expected 1 answer line"),                 # cut at its first number
    (b"relay read 0\r\nmaybe\r\n>", "neither on nor off"),
    (b"relay read 1\r\noff\r\n>", "echo"),                          # another command's reply
    (b"relay read 0\r\n\xff\r\n>", "not ASCII"),
])
def test_a_reply_that_is_not_the_state_of_this_relay_is_a_protocol_error(reply, match):
    valve, t = relay([(b"relay read 0\r", reply)])
    with t, pytest.raises(ProtocolError, match=match):
        valve.is_open()


def test_a_duplicated_reply_is_stale_before_the_next_query_and_a_timeout_is_a_timeout():
    valve, t = relay([(b"relay read 0\r", b"relay read 0\r\non\r\n>" * 2)])
    with t:
        assert valve.is_open() is True
        with pytest.raises(StaleReply):
            valve.is_open()
    valve, t = relay([(b"relay read 0\r", TIMEOUT)])
    with t, pytest.raises(InstrumentTimeout):
        valve.is_open()


def test_channel_bounds_and_bad_keys_are_one_line_each():
    base = {"bench": {"name": "x"}, "roles": {}}
    with pytest.raises(ConfigError) as exc:
        check_bench({**base, "instruments": {"v": {"driver": "numato-relay", "url": "serial:///dev/ttyACM0",
                                                   "channel": 32, "colour": "red"}}})
    lines = exc.value.problems
    assert len(lines) == 2 and any("instruments.v.channel" in x for x in lines) \
        and any("instruments.v.colour" in x for x in lines)


def test_supply_valve_must_name_a_valve_of_the_bench():
    mfc = {"driver": "alicat-mc", "url": "serial:///dev/ttyUSB0", "supply_valve": "gas_valve"}
    valve = {"driver": "numato-relay", "url": "serial:///dev/ttyACM0"}
    bench = check_bench({"instruments": {"wet_mfc": mfc, "gas_valve": valve}})
    assert dict(bench.instruments["wet_mfc"])["supply_valve"] == "gas_valve"
    with pytest.raises(ConfigError, match="instruments.wet_mfc.supply_valve: must name another instrument"):
        check_bench({"instruments": {"wet_mfc": mfc, "valve": valve}})
    with pytest.raises(ConfigError, match="is not a Valve"):
        check_bench({"instruments": {"wet_mfc": mfc, "gas_valve": {"driver": "alicat-mc", "url": "serial:///x"}}})


# --- the stop report ---------------------------------------------------------------------------

LOST = "link lost, reconnect failed after 3 attempts (InstrumentTimeout: wet_mfc: no bytes for 1 s)"


def test_a_controller_behind_a_confirmed_closed_valve_is_not_maybe_outputting():
    results = [StopResult("wet_mfc", "alicat-mc", False, LOST), StopResult("dry_mfc", "alicat-mc", True),
               StopResult("gas_valve", "numato-relay", True)]
    contained, unconfirmed = stop_report(results, {"wet_mfc": "gas_valve", "dry_mfc": "gas_valve"})
    assert unconfirmed == []
    assert contained == [f"wet_mfc: its link is lost ({LOST}); its supply valve gas_valve closed (confirmed)"]


def test_a_controller_whose_valve_is_unconfirmed_too_may_still_be_outputting():
    results = [StopResult("wet_mfc", "alicat-mc", False, LOST),
               StopResult("gas_valve", "numato-relay", False, "valve not closed: the relay reads on")]
    contained, unconfirmed = stop_report(results, {"wet_mfc": "gas_valve"})
    assert contained == [] and [r.instrument for r in unconfirmed] == ["wet_mfc", "gas_valve"]
    # without a supply valve declared, a dead controller is reported as before
    contained, unconfirmed = stop_report(results[:1], {})
    assert contained == [] and [r.instrument for r in unconfirmed] == ["wet_mfc"]


# --- the driver against the simulator, and the simulated valve on the box ------------------------

def test_driver_and_simulator_on_a_pty_switch_the_box_supply():
    """Written apart (the simulator from Numato's guides): the driver opens, reads and stops the
    valve through a pty, and the box's supply follows relay 0; an unknown command is answered by
    its echo and the prompt only."""
    from capillab.drivers.transport import open_transport
    from capillab.simulators.bench import _supply_relay
    from capillab.simulators.humidity_sim import EnvironmentBox
    from capillab.simulators.server import PtyServer

    box = EnvironmentBox()
    sim = _supply_relay(box)
    server = PtyServer(sim)
    t = open_transport(server.url, name="gas_valve", timeout=1.0)
    try:
        valve = NumatoRelay(t, 0, name="gas_valve")
        assert valve.firmware == "00000008" and box.supply_open is False       # closed at power-up
        valve.open_valve()
        assert box.supply_open is True and sim.energised(0) and valve.is_open()
        valve.stop()
        assert box.supply_open is False and not sim.energised(0) and not valve.is_open()
        t.write(b"relay toggle 0\r")
        assert t.read_until(b">") == b"relay toggle 0\r\n>"
        t.write(b"relay readall\r")
        assert t.read_until(b">") == b"relay readall\r\n00\r\n>"
    finally:
        t.close()
        server.stop()


def test_a_closed_supply_valve_stops_every_flow_whatever_the_setpoints(simulated_time):
    """With the supply shut no gas reaches either controller: the measured mass flow decays to
    0 with the controller's lag, the box gets no flow and only leaks toward the room; the
    setpoint is kept, and the flow comes back when the valve opens."""
    from capillab import clock
    from capillab.simulators.bench import _supply_relay
    from capillab.simulators.humidity_sim import SLPM, AlicatSim, BoxConfig, EnvironmentBox

    box = EnvironmentBox(BoxConfig(volume=2.5e-6, rh_start=0.45, rh_room=0.45))
    relay = _supply_relay(box)
    wet = AlicatSim(box, "wet", "B")

    def mass():
        return float(wet.feed(b"B\r").split()[4])

    assert float(wet.feed(b"BS0.8000\r").split()[5]) == 0.8            # the setpoint is taken ...
    clock.sleep(0.5)
    assert box.flows["wet"] == 0.0 and mass() == pytest.approx(0.0, abs=1e-3)   # ... no gas flows
    assert box.humidity() == pytest.approx(0.45, abs=1e-9)
    relay.feed(b"relay on 0\r")
    clock.sleep(0.5)                                                   # ten lags of 50 ms
    assert box.flows["wet"] == pytest.approx(0.8 * SLPM) and mass() == pytest.approx(0.8, abs=2e-3)
    clock.sleep(1.0)
    humid = box.humidity()
    assert humid > 0.9                                     # 1 s of 0.8 SLPM of wet air in 2.5 mL
    relay.feed(b"relay off 0\r")
    clock.sleep(0.5)
    assert box.flows["wet"] == 0.0 and mass() == pytest.approx(0.0, abs=1e-3)
    assert wet.setpoint == pytest.approx(0.8)
    # closed, the box relaxes to the room's humidity with its leak's time constant (60 s) only
    clock.sleep(6.0)
    assert box.humidity() == pytest.approx(0.45 + (humid - 0.45) * math.exp(-6.5 / box.cfg.leak_time), rel=1e-9)


class _DeadController:
    """A flow controller on a serial line that died: its stop cannot be sent."""

    def stop(self):
        raise OSError("wet_mfc: no bytes for 1 s")


class _Valve:
    def __init__(self, closes: bool):
        self.closes = closes

    def stop(self):
        if not self.closes:
            raise CommandRejected("gas_valve", "valve not closed: the relay reads on", "relay off 0")


@pytest.mark.parametrize("closes", [True, False])
def test_the_run_reports_a_dead_controller_by_its_supply_valve(tmp_path, closes):
    """On fakes, through the engine: the controller's stop fails; its valve closed (confirmed)
    contains it, and the run still fails with the controller named; the valve unconfirmed, both
    may still be outputting."""
    from fakes import FakeInstruments

    from capillab.daq.engine import RunContext, run_protocol
    from capillab.daq.recorder import RunRecorder
    from capillab.protocols.base import Protocol

    class Quiet(Protocol):
        NAME = "quiet"

        def run(self, ctx):
            pass

    bench = FakeInstruments(wet_mfc=_DeadController(), gas_valve=_Valve(closes))
    bench.valves = {"wet_mfc": "gas_valve"}
    rec = RunRecorder(tmp_path / "q.h5", "quiet", {}, {})
    status, reason = run_protocol(Quiet({}), RunContext(bench, rec, {}, {}))
    rec.close(status, reason)
    assert status == "failed"
    if closes:
        assert reason.startswith("wet_mfc: its stop is not confirmed")
        assert "its supply valve gas_valve closed (confirmed)" in reason and "may still be" not in reason
    else:
        assert "supply valve" not in reason
        assert "wet_mfc (" in reason and "gas_valve (" in reason and "may still be moving or outputting" in reason


def test_a_controller_whose_line_stalls_is_shut_by_the_bench_valve():
    """The in-process afm bench (its own simulated clock), its real instruments: the wet Alicat
    flowing, its line dies for good; the stops set the dry one to 0, close the valve (read back
    off), fail to reach the wet one even on a fresh link, and the report contains it by its
    supply valve. In the box no gas flows although the wet controller still holds its setpoint."""
    from capillab.daq.engine import stop_everything
    from capillab.daq.instruments import Instruments
    from capillab.simulators.bench import SimulatedBench
    from capillab.simulators.humidity_sim import SLPM

    bench = SimulatedBench.start("afm", in_process=True)
    try:
        inst = Instruments(bench.config, in_process=bench.in_process)
        inst.connect()
        assert inst.supply_valves() == {"dry_mfc": "gas_valve", "wet_mfc": "gas_valve"}
        inst.role("gas_valve", Valve).open_valve()
        inst.by_name["wet_mfc"].set_flow(0.8 * SLPM)
        box = bench.world.box
        assert box.supply_open and box.flows["wet"] == pytest.approx(0.8 * SLPM)
        wet = next(s.instrument for s in bench.servers if getattr(s.instrument, "line", None) == "wet")
        wet.feed = lambda data: b""          # the line is dead both ways: nothing reaches the unit
        results = stop_everything(inst, "wet_mfc")
        contained, unconfirmed = stop_report(results, inst.supply_valves())
        assert unconfirmed == [] and len(contained) == 1 and contained[0].startswith("wet_mfc: its link is lost")
        assert [r.instrument for r in results if r.ok][-2:] == ["gas_valve", "daq"]      # valve after the rest
        assert box.supply_open is False and box.flows == {"dry": 0.0, "wet": 0.0}
        assert wet.setpoint == pytest.approx(0.8, abs=1e-3)                    # held, but shut off
        inst.close()
    finally:
        bench.stop()
