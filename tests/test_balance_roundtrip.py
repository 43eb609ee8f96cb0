"""The MT-SICS driver against the simulated balance (written from the references, not from the
driver) over a pty, a hand-written client byte for byte, and the cell's physics: drift,
draughts, the stability criterion, over/underload and the wire faults."""
import os
import select
import time

import pytest

from capillab.drivers.errors import CommandRejected, InstrumentTimeout, OutOfRange, ProtocolError
from capillab.drivers.mettler_sics import MettlerSICS
from capillab.drivers.registry import spec
from capillab.drivers.transport import open_transport
from capillab.simulators.balance_sim import (
    BalanceConfig,
    BalancePtyServer,
    MTSICSBalanceSim,
    normal,
)
from capillab.simulators.bench import SimulatedBench


class Pan:
    def __init__(self, mass=0.0):
        self.mass = mass

    def __call__(self, t):
        return self.mass


@pytest.fixture
def rig():
    made = []

    def make(mass=0.1, timeout=1.0, **cfg):
        pan = Pan(mass)
        sim = MTSICSBalanceSim(pan, BalanceConfig(**cfg))
        server = BalancePtyServer(sim)
        t = open_transport(server.url, name="bal", timeout=timeout)
        made.append((server, t))
        return pan, sim, server, t
    yield make
    for server, t in made:
        t.close()
        server.stop()


def test_driver_reads_stable_and_immediate_weights(rig):
    pan, sim, server, t = rig(mass=0.1234567, drift_rate=0.0)
    bal = MettlerSICS(t, name="bal", stable_timeout=5.0)
    assert bal.serial == sim.cfg.serial
    r = bal.read_mass(stable=True)
    assert r.stable and r.unit == "g" and r.mass == pytest.approx(0.1234567, abs=2e-6)
    assert bal.read_mass().mass == pytest.approx(0.1234567, abs=3e-6)
    assert sim.commands[:2] == ["SI", "I4"]


def test_tare_zero_and_reset(rig):
    pan, sim, server, t = rig(mass=0.05, drift_rate=0.0)
    bal = MettlerSICS(t, name="bal", stable_timeout=5.0)
    assert bal.tare() == pytest.approx(0.05, abs=2e-6)
    assert bal.read_mass(stable=True).mass == pytest.approx(0.0, abs=2e-6)
    pan.mass = 0.08
    assert bal.read_mass(stable=True).mass == pytest.approx(0.03, abs=2e-6)
    assert bal.reset() == sim.cfg.serial                     # @ clears the tare (OHAUS p. EN-105)
    assert bal.read_mass(stable=True).mass == pytest.approx(0.08, abs=2e-6)
    pan.mass = 0.005                                         # within +-2 % of 620 g: zeroed
    bal.zero()
    assert bal.read_mass(stable=True).mass == pytest.approx(0.0, abs=2e-6)
    pan.mass = 0.1                                           # beyond the zero range
    with pytest.raises(OutOfRange):
        bal.zero()


def test_sir_streams_and_is_cancelled(rig):
    pan, sim, server, t = rig(mass=0.2)
    bal = MettlerSICS(t, name="bal")
    out = bal.stream(3)                                        # at once, then 250 ms apart
    assert len(out) == 3 and all(r.mass == pytest.approx(0.2, abs=5e-6) for r in out)
    assert not sim.repeating                                   # SI cancelled it
    assert bal.read_mass().mass == pytest.approx(0.2, abs=5e-6)


def _simulated(mass=0.2, **cfg):
    now = [0.0]
    sim = MTSICSBalanceSim(lambda t: mass, BalanceConfig(**cfg), clock=lambda: now[0],
                           sleep=lambda s: now.__setitem__(0, now[0] + s))
    return sim, now


def test_sir_lines_come_four_a_second_on_the_balances_clock():
    """SIR: a line at once, then one every 250 ms until cancelled (OHAUS p. EN-105)."""
    sim, now = _simulated()
    first = sim.feed(b"SIR\r\n")
    assert first.startswith(b"S S ") and first.endswith(b" g\r\n")
    now[0] = 1.0
    assert sim.tick().count(b"\r\n") == 4                     # 0.25, 0.5, 0.75, 1.0 s
    sim.feed(b"SI\r\n")
    now[0] = 2.0
    assert sim.tick() == b""


def test_no_stable_weight_answers_i_after_the_timeout_on_the_balances_clock():
    sim, now = _simulated(draught=2e-5)
    assert sim.feed(b"S\r\n") == b"S I\r\n"
    assert now[0] == pytest.approx(sim.cfg.stability_timeout)
    assert sim.feed(b"Z\r\n") == b"Z I\r\n" and sim.feed(b"T\r\n") == b"T I\r\n"


def test_overload_underload_and_no_stability(rig):
    # the balance gives up on stability after 0.25 s here (its default, 3 s, is only waiting)
    pan, sim, server, t = rig(mass=0.7, stability_timeout=0.25)
    bal = MettlerSICS(t, name="bal", stable_timeout=5.0)
    with pytest.raises(OutOfRange, match="overload"):
        bal.read_mass()
    with pytest.raises(OutOfRange, match="overload"):
        bal.read_mass(stable=True)
    pan.mass = -0.01                                           # pan lifted
    with pytest.raises(OutOfRange, match="underload"):
        bal.read_mass()
    pan.mass = 0.1
    sim.set_draught(2e-5)                                      # a door open: never stable
    r = bal.read_mass()
    assert not r.stable
    with pytest.raises(CommandRejected, match="not executable"):
        bal.read_mass(stable=True)
    sim.set_draught(0.0)
    sim.make_busy(10.0)
    with pytest.raises(CommandRejected):
        bal.tare()


def test_drift_is_seen_over_time():
    """The cell's zero drifts at drift_rate: read on a simulated clock over an hour."""
    now = [0.0]
    sim = MTSICSBalanceSim(lambda t: 0.1, BalanceConfig(drift_rate=1e-9, noise=0.0),
                           clock=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s))
    first = sim.feed(b"SI\r\n")
    now[0] = 3600.0
    last = sim.feed(b"SI\r\n")
    g0, g1 = (float(x.split()[2]) for x in (first, last))
    assert g1 - g0 == pytest.approx(0.0036, abs=1e-3)         # 3.6 mg in an hour, in g (1 mg digits)


def test_hand_written_client_byte_for_byte(rig):
    """The manual's formats, seen raw on the wire (Reference Manual p. 8-10; OHAUS p. EN-105)."""
    pan, sim, server, t = rig(mass=0.1, drift_rate=0.0, noise=0.0)
    fd = os.open(server.path, os.O_RDWR | os.O_NOCTTY)
    try:
        def ask(cmd, wait=0.3):
            # up to ``wait`` for the reply's CR LF, then 50 ms more for anything sent after it
            os.write(fd, cmd)
            end, out = time.monotonic() + wait, b""
            while time.monotonic() < end:
                r, _, _ = select.select([fd], [], [], 0.02)
                if r:
                    out += os.read(fd, 4096)
                if out.endswith(b"\r\n"):
                    end = min(end, time.monotonic() + 0.05)
            return out
        assert ask(b"I4\r\n") == b'I4 A "B318492711"\r\n'
        assert ask(b"SI\r\n", 0.2) == b"S S    100.000 g\r\n"
        assert ask(b"S\r\n", 1.5) == b"S S    100.000 g\r\n"
        assert ask(b"T\r\n", 1.5) == b"T S    100.000 g\r\n"
        assert ask(b"SI\r\n") == b"S S      0.000 g\r\n"
        assert ask(b"Z\r\n", 1.5) == b"Z +\r\n"                  # 100 g is beyond +-2 % of 620 g
        assert ask(b"@\r\n") == b'I4 A "B318492711"\r\n'
        assert ask(b"XYZ\r\n") == b"ES\r\n"
        assert ask(b"si\r\n") == b"ES\r\n"                        # commands only in upper case
        assert ask(b"S 5\r\n") == b"EL\r\n"
        assert ask(b"S\xff\r\n") == b"ET\r\n"
        assert ask(b"I2\r\n") == b'I2 A "MS603TS 620.000 g"\r\n'
        pan.mass = 0.65
        assert ask(b"SI\r\n") == b"S +\r\n"
        pan.mass = -0.01
        assert ask(b"S\r\n") == b"S -\r\n"
    finally:
        os.close(fd)


def test_wire_faults_fail_cleanly(rig):
    pan, sim, server, t = rig(mass=0.1, timeout=0.2)          # the dropped reply waits it out
    bal = MettlerSICS(t, name="bal")
    server.set_faults(["garble@after=0:^SI$"], name="bal")
    with pytest.raises(ProtocolError):
        bal.read_mass()
    server.set_faults(["drop@after=0"], name="bal")
    with pytest.raises(InstrumentTimeout):
        bal.read_mass()
    server.set_faults(["nan@after=0"], name="bal")
    with pytest.raises(ProtocolError):
        bal.read_mass()


def test_served_by_the_bench_and_built_from_its_config():
    bench = SimulatedBench.start("mettler-balance")
    try:
        cfg = bench.config["instruments"]["mettler-balance"]
        s = spec(cfg["driver"])
        bal = s.build(s.config(**cfg), "mettler-balance", {}, {})
        # a 0.3 s stability window instead of the cell's 1 s: the stable read waits less
        bench.instrument.cfg.stability_window = 0.3
        try:
            bench.world.place(0.0421)
            time.sleep(0.15)                                     # the cell's next filtered sample
            assert bal.read_mass(stable=True).mass == pytest.approx(0.0421, abs=3e-6)
        finally:
            bal.close()
        assert "mettler-sics" in bench.toml
    finally:
        bench.stop()


def test_noise_is_a_function_of_seed_and_index():
    assert normal(3, 10) == normal(3, 10) and normal(3, 10) != normal(4, 10)
    xs = [normal(1, k) for k in range(20000)]
    mean = sum(xs) / len(xs)
    var = sum((x - mean) ** 2 for x in xs) / len(xs)
    assert abs(mean) < 0.03 and var == pytest.approx(1.0, abs=0.04)
