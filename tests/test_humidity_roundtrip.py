"""The HMT330 and Alicat drivers against their simulators (written from the references, not from
the drivers) on ptys, and the environmental box's mixing physics (through the same drivers on
in-process serial links, on the simulated clock)."""
import math

import pytest

from capillab import clock
from capillab.drivers.alicat import AlicatMFC
from capillab.drivers.errors import InstrumentTimeout, ProtocolError
from capillab.drivers.transport import open_transport
from capillab.drivers.vaisala_hmt import VaisalaHMT
from capillab.simulators.humidity_sim import (
    SLPM,
    AlicatSim,
    BoxConfig,
    EnvironmentBox,
    HMT330Sim,
    PushPtyServer,
)
from capillab.simulators.server import LoopbackServer, PtyServer


@pytest.fixture
def box_bench():
    box = EnvironmentBox(BoxConfig(volume=2.5e-6, rh_start=0.4, rh_noise=0.0))
    servers = [PushPtyServer(HMT330Sim(box, interval=0.05)), PtyServer(AlicatSim(box, "dry", "A")),
               PtyServer(AlicatSim(box, "wet", "B"))]
    links = []

    def link(i, timeout=1.0):
        t = open_transport(servers[i].url, name=f"link{i}", timeout=timeout)
        links.append(t)
        return t
    yield box, servers, link
    for t in links:
        t.close()
    for s in servers:
        s.stop()


@pytest.fixture
def box_on_simulated_time(simulated_time):
    """The box of ``box_bench`` with its three instruments on in-process serial links at their
    baud rates (as inside ``--sim``): the same bytes, on the simulated clock, so the box's time
    constants pass without waiting on the wall clock."""
    box = EnvironmentBox(BoxConfig(volume=2.5e-6, rh_start=0.4, rh_noise=0.0))
    servers = [LoopbackServer(HMT330Sim(box, interval=0.05), baudrate=4800),
               LoopbackServer(AlicatSim(box, "dry", "A"), baudrate=19200),
               LoopbackServer(AlicatSim(box, "wet", "B"), baudrate=19200)]
    links = [open_transport(s.url, name=f"link{i}", timeout=1.0) for i, s in enumerate(servers)]
    yield box, servers, links
    for t in links:
        t.close()
    for s in servers:
        s.stop()


def test_mixing_sets_the_humidity_with_the_box_time_constant(box_on_simulated_time):
    """RH -> (Q_w RH_wet + Q_d RH_dry) / Q with tau = V / Q (well-mixed box)."""
    box, servers, links = box_on_simulated_time
    hmt = VaisalaHMT(links[0], name="hmt")
    dry = AlicatMFC(links[1], "A", name="dry", full_scale=SLPM)
    wet = AlicatMFC(links[2], "B", name="wet", full_scale=SLPM)
    rh0, temp = hmt.read_humidity()
    assert rh0 == pytest.approx(0.4, abs=2e-4) and temp == pytest.approx(293.15, abs=0.02)
    before_set = clock.now()
    wet.set_flow(0.6 * SLPM)
    dry.set_flow(0.4 * SLPM)
    after_set = clock.now()
    cfg = box.cfg
    mix = 0.6 * cfg.rh_wet + 0.4 * cfg.rh_dry
    tau = cfg.volume / SLPM
    clock.sleep(tau)
    before_read = clock.now()
    rh1, _ = hmt.read_humidity()
    after_read = clock.now()
    # one time constant (and the leak, 60 s, barely): 1 - 1/e of the way. Between the two sets
    # the wet line flows alone (towards rh_wet, with tau = V / 0.6 Q) for the second set's
    # exchange, on the serial line's time, then both mix until the read; the spans around the
    # sets and the read bound both phases
    def after(wet_alone: float, mixing: float) -> float:
        rh = cfg.rh_wet + (0.4 - cfg.rh_wet) * math.exp(-wet_alone / (cfg.volume / (0.6 * SLPM)))
        return mix + (rh - mix) * math.exp(-mixing / tau)

    low = after(0.0, before_read - after_set)
    high = after(after_set - before_set, after_read - before_set)
    assert low - 2e-4 <= rh1 <= high + 2e-4
    clock.sleep(8 * tau)
    assert hmt.read_humidity()[0] == pytest.approx(mix, abs=2e-3)
    assert wet.flow() == pytest.approx(0.6 * SLPM, rel=0.01) and dry.setpoint() == pytest.approx(0.4 * SLPM)
    # the wet line closed: back to dry air
    wet.hold_closed()
    clock.sleep(6 * tau)
    assert hmt.read_humidity()[0] < 0.1
    assert servers[2].instrument.hold


def test_continuous_output_and_form_round_trip(box_bench):
    box, servers, link = box_bench
    hmt = VaisalaHMT(link(0), name="hmt")
    readings = hmt.stream(3)
    assert len(readings) == 3 and all(r[0] == pytest.approx(0.4, abs=1e-3) for r in readings)
    assert hmt.read_humidity()[0] == pytest.approx(0.4, abs=1e-3)       # S stopped it: SEND works again
    assert servers[0].instrument.commands[:2] == ["S", f"FORM {hmt.form}"]


def test_a_unit_answers_only_its_own_id(box_bench):
    """Alicat MC-Series manual p. 36: each unit answers its own ID; the others stay silent."""
    _, _, link = box_bench
    with pytest.raises(InstrumentTimeout):
        AlicatMFC(link(1, timeout=0.2), "B", name="wrong-id")


def test_garbled_replies_are_protocol_errors(box_bench):
    """simulators/faults.py at the wire: a garbled reading never becomes a value."""
    _, servers, link = box_bench
    hmt = VaisalaHMT(link(0), name="hmt")
    servers[0].set_faults(["garble@after=0:SEND"], name="hmt")
    with pytest.raises(ProtocolError):
        hmt.read_humidity()
    mfc = AlicatMFC(link(1), "A", name="dry", full_scale=SLPM)
    servers[1].set_faults(["nan@after=0"], name="dry")
    with pytest.raises(ProtocolError):
        mfc.poll()


def test_operator_sets_humidity_by_hand(simulated_time):
    box = EnvironmentBox(BoxConfig(manual_time=0.05, rh_noise=0.0))
    box.set_humidity(0.8)
    clock.sleep(0.5)
    assert box.humidity() == pytest.approx(0.8, abs=0.01)
    with pytest.raises(ValueError):
        box.set_humidity(1.5)
