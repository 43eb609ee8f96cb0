"""PI's own PIPython against the simulated C-863, E-709 (GCS 2.0, TCP) and E-816 (GCS 1, TCP and a
pty), over real transports (simulators.server.TcpServer / PtyServer). One test per exchange; after
each, ``ERR?`` (which PIPython itself sends after every command) must be 0. Skipped without
PIPython (test extra)."""
import time

import pytest

from capillab.simulators.pi_gcs1_sim import PIE816Sim
from capillab.simulators.pi_sim import PIGCSSim
from capillab.simulators.server import PtyServer, TcpServer
from capillab.simulators.world import PullOffWorld

pipython = pytest.importorskip("pipython")
from pipython import GCSDevice, GCSError, gcserror  # noqa: E402
from pipython.pidevice.gcs2.gcs2datarectools import getservotime  # noqa: E402
from pipython.pidevice.interfaces.piserial import PISerial  # noqa: E402
from pipython.pidevice.interfaces.pisocket import PISocket  # noqa: E402


class OnceClosedSocket(PISocket):
    """PIPython's socket gateway, closed once: its GCSDevice closes the gateway on leaving the
    with-block and again when it is collected (``GCSDevice.__del__``, pipython 2.13), and the
    second ``shutdown`` of the closed socket raises EBADF inside ``__del__``, where pytest
    reports it against whichever test the collection happens in."""

    def close(self):
        if self.connected:
            super().close()


def _wait(dev, axis, timeout=5.0):
    end = time.monotonic() + timeout
    while not dev.qONT(axis)[axis]:
        assert time.monotonic() < end, "not on target"
        time.sleep(0.01)


@pytest.fixture(scope="module")
def world():
    return PullOffWorld()


@pytest.fixture(scope="module", params=["C-863", "E-709"])
def gcs2(request, world):
    if request.param == "C-863":
        sim = PIGCSSim(world, world.stage, "C-863", reference_position=world.cfg.stage_start)
    else:
        sim = PIGCSSim(world, world.fine, "E-709")
    server = TcpServer(sim)
    with GCSDevice(gateway=OnceClosedSocket(server.host, server.port)) as dev:   # the with-block unregisters it
        yield dev, sim
    server.stop()


def _clean(dev, sim):
    assert dev.qERR() == 0 and sim.error == 0


def test_gcs2_identification(gcs2):
    dev, sim = gcs2
    assert "Physik Instrumente" in dev.qIDN()
    assert dev.devname.startswith(sim.model)
    _clean(dev, sim)


def test_gcs2_syntax_version(gcs2):
    dev, sim = gcs2
    assert dev.qCSV() == 2.0
    _clean(dev, sim)


def test_gcs2_axes(gcs2):
    dev, sim = gcs2
    assert dev.qSAI() == [sim.name] and dev.axes == [sim.name]
    _clean(dev, sim)


def test_gcs2_help_lists_set_and_query_forms(gcs2):
    dev, sim = gcs2
    text = dev.qHLP()
    listed = {line.strip() for line in text.splitlines()[1:-1]}
    assert {"SPA", "SPA?", "MOV", "MOV?", "HPA?"} <= listed
    assert dev.HasSPA() and dev.HasqSPA() and dev.HasMOV() and dev.HasqHPA()
    assert ("WAV" in listed) == (sim.model == "E-709")
    assert ("FRF" in listed) == (sim.model == "C-863")           # the E-709 has no reference move
    _clean(dev, sim)


def test_gcs2_parameter_help(gcs2):
    dev, sim = gcs2
    text = dev.qHPA()
    assert "0xE000200" in text.replace("0x0E", "0xE")
    _clean(dev, sim)


def test_gcs2_servo_time(gcs2):
    dev, sim = gcs2
    assert getservotime(dev) == pytest.approx(sim.servo_cycle)
    _clean(dev, sim)


def test_gcs2_read_and_write_a_parameter(gcs2):
    dev, sim = gcs2
    axis = sim.name
    all_params = dev.qSPA()
    assert 0x49 in all_params[axis]
    vel = dev.qSPA(axis, 0x49)[axis][0x49]
    dev.SPA(axis, 0x49, vel / 2)
    assert dev.qVEL(axis)[axis] == pytest.approx(vel / 2)
    dev.SPA(axis, 0x49, vel)
    _clean(dev, sim)


def test_gcs2_read_only_parameter_is_refused(gcs2):
    dev, sim = gcs2
    with pytest.raises(GCSError):
        dev.SPA(sim.name, 0x0E000200, 1e-4)
    assert sim.error == 0


def test_gcs2_servo(gcs2):
    dev, sim = gcs2
    axis = sim.name
    dev.SVO(axis, True)
    assert dev.qSVO(axis)[axis] is True
    _clean(dev, sim)


def test_gcs2_reference(gcs2):
    dev, sim = gcs2
    axis = sim.name
    dev.SVO(axis, True)
    if sim.model == "C-863":
        dev.FRF(axis)
        _wait(dev, axis, timeout=60)
    assert dev.qFRF(axis)[axis] is True
    _clean(dev, sim)


def test_gcs2_limits(gcs2):
    dev, sim = gcs2
    axis = sim.name
    lo, hi = dev.qTMN(axis)[axis], dev.qTMX(axis)[axis]
    assert lo < hi
    assert dev.qNLM(axis)[axis] == pytest.approx(lo) and dev.qPLM(axis)[axis] == pytest.approx(hi)
    _clean(dev, sim)


def test_gcs2_move_and_position(gcs2):
    dev, sim = gcs2
    axis = sim.name
    lo, hi = dev.qTMN(axis)[axis], dev.qTMX(axis)[axis]
    start = dev.qPOS(axis)[axis]
    # 2 % of the range (0.5 mm on the C-863, 4 um on the E-709): far beyond the tolerance below,
    # and a fraction of a second at the controllers' default velocities
    target = start + 0.02 * (hi - lo) if start + 0.02 * (hi - lo) <= hi else start - 0.02 * (hi - lo)
    dev.MOV(axis, target)
    assert dev.qMOV(axis)[axis] == pytest.approx(target)
    _wait(dev, axis, timeout=60)
    assert dev.qPOS(axis)[axis] == pytest.approx(target, abs=1e-3 * (hi - lo))
    _clean(dev, sim)


def test_gcs2_relative_move(gcs2):
    dev, sim = gcs2
    axis = sim.name
    start = dev.qMOV(axis)[axis]
    step = 0.01 * (dev.qTMX(axis)[axis] - dev.qTMN(axis)[axis])
    dev.MVR(axis, step)
    assert dev.qMOV(axis)[axis] == pytest.approx(start + step)
    _wait(dev, axis, timeout=60)
    _clean(dev, sim)


def test_gcs2_velocity(gcs2):
    dev, sim = gcs2
    axis = sim.name
    v = dev.qVEL(axis)[axis]
    dev.VEL(axis, v)
    assert dev.qVEL(axis)[axis] == pytest.approx(v)
    _clean(dev, sim)


def test_gcs2_moving_and_ready_bytes(gcs2):
    dev, sim = gcs2
    axis = sim.name
    assert dev.IsMoving(axis)[axis] is False
    assert dev.IsControllerReady() is True
    _clean(dev, sim)


def test_gcs2_halt_sets_error_10(gcs2):
    dev, sim = gcs2
    axis = sim.name
    with pytest.raises(GCSError) as info:        # PIPython reads ERR? after HLT: 10
        dev.HLT(axis)
    assert info.value == gcserror.E10_PI_CNTR_STOP
    _clean(dev, sim)


def test_gcs2_stop_all_raises_error_10(gcs2):
    dev, sim = gcs2
    with pytest.raises(GCSError) as info:
        dev.StopAll()
    assert info.value == gcserror.E10_PI_CNTR_STOP
    _clean(dev, sim)


def test_gcs2_unknown_command_is_error_2(gcs2):
    dev, sim = gcs2
    with pytest.raises(GCSError) as info:
        dev.send("XYZ 1")
    assert info.value == gcserror.E2_PI_CNTR_UNKNOWN_COMMAND
    _clean(dev, sim)


def test_gcs2_wave_generator(gcs2):
    dev, sim = gcs2
    if sim.model == "C-863":
        assert not dev.HasWAV_SIN_P()
        return
    axis = sim.name
    lo, hi = dev.qTMN(axis)[axis], dev.qTMX(axis)[axis]
    dev.WAV_SIN_P(table=1, firstpoint=0, numpoints=100, append="X", center=50, amplitude=0.1 * (hi - lo),
                  offset=lo + 0.4 * (hi - lo), seglength=100)
    dev.WSL(1, 1)
    dev.WGC(1, 200)                  # 200 x 100 points x 50 us: still running when WGO? asks
    dev.WTR(1, 1, 0)
    assert dev.qWSL(1)[1] == 1 and dev.qWGC(1)[1] == 200 and dev.qWTR(1)[1] == [1, 0]
    assert dev.qWAV(1, 1)[1][1] == 100
    dev.WGO(1, 1)
    assert dev.qWGO(1)[1] == 1
    dev.WGO(1, 0)
    _clean(dev, sim)


# --- E-816 (GCS 1) --------------------------------------------------------------------------------

@pytest.fixture(scope="module", params=["tcp", "pty"])
def e816(request):
    sim = PIE816Sim(settle=0.002)
    if request.param == "tcp":
        server = TcpServer(sim)
        gateway = OnceClosedSocket(server.host, server.port)
    else:
        server = PtyServer(sim)
        gateway = PISerial(server.path, 115200)
    with GCSDevice(gateway=gateway) as dev:
        yield dev, sim
    server.stop()


def test_e816_identification(e816):
    dev, sim = e816
    assert "PI-E816" in dev.qIDN() and dev.devname == "E-816"
    _clean(dev, sim)


def test_e816_syntax_version(e816):
    dev, sim = e816
    assert dev.qCSV() == 1.0
    _clean(dev, sim)


def test_e816_axes(e816):
    dev, sim = e816
    assert dev.qSAI() == ["A"] and dev.axes == ["A"]
    _clean(dev, sim)


def test_e816_help(e816):
    dev, sim = e816
    listed = {line.strip() for line in dev.qHLP().splitlines()[1:-1]}
    assert {"SAI?", "MOV", "SVA", "POS?"} <= listed
    _clean(dev, sim)


def test_e816_servo(e816):
    dev, sim = e816
    dev.SVO("A", True)
    assert dev.qSVO("A")["A"] is True
    _clean(dev, sim)


def test_e816_move_and_position(e816):
    dev, sim = e816
    dev.SVO("A", True)
    dev.MOV("A", 12.5)
    assert dev.qMOV("A")["A"] == pytest.approx(12.5)
    _wait(dev, "A")
    assert dev.qPOS("A")["A"] == pytest.approx(12.5, abs=1e-2)
    _clean(dev, sim)


def test_e816_relative_move(e816):
    dev, sim = e816
    dev.SVO("A", True)
    start = dev.qMOV("A")["A"]
    dev.MVR("A", 1.0)
    assert dev.qMOV("A")["A"] == pytest.approx(start + 1.0)
    _wait(dev, "A")
    _clean(dev, sim)


def test_e816_voltage_and_overflow(e816):
    dev, sim = e816
    assert dev.qVOL("A")["A"] == pytest.approx(sim._output(), abs=1e-3)
    assert dev.qOVF("A")["A"] is False
    _clean(dev, sim)


def test_e816_open_loop_voltage(e816):
    dev, sim = e816
    dev.SVO("A", False)
    dev.SVA("A", 20.0)
    assert dev.qSVA("A")["A"] == pytest.approx(20.0)
    dev.SVR("A", 1.0)
    assert dev.qSVA("A")["A"] == pytest.approx(21.0)
    dev.SVO("A", True)
    _clean(dev, sim)


def test_e816_baud_rate(e816):
    dev, sim = e816
    assert dev.qBDR() == 115200
    _clean(dev, sim)


def test_e816_drift_compensation(e816):
    dev, sim = e816
    dev.DCO("A", True)
    assert dev.qDCO("A")["A"] is True
    dev.DCO("A", False)
    _clean(dev, sim)


def test_e816_averaging_and_channel(e816):
    dev, sim = e816
    dev.AVG(8)
    assert dev.qAVG() == 8
    assert dev.qSCH().strip() == "A"
    _clean(dev, sim)


def test_e816_stop_all(e816):
    dev, sim = e816
    with pytest.raises(GCSError) as info:
        dev.StopAll()
    assert info.value == gcserror.E10_PI_CNTR_STOP
    _clean(dev, sim)


def test_e816_unknown_command_is_error_2(e816):
    dev, sim = e816
    with pytest.raises(GCSError) as info:
        dev.send("FRF A")
    assert info.value == gcserror.E2_PI_CNTR_UNKNOWN_COMMAND
    _clean(dev, sim)


def test_gcs2_every_listed_command_is_served(gcs2):
    """HLP? lists nothing the simulator would answer with error 2 (MS163E: the commands the
    controller supports)."""
    dev, sim = gcs2
    listed = [line.strip() for line in dev.qHLP().splitlines()[1:-1]]
    assert listed == sim.commands()
    probe = PIGCSSim(sim.world, sim.axis, sim.model)
    for cmd in listed:
        if cmd.startswith("#") or cmd in ("STP", "HLT", "FRF", "WGO", "MOV", "MVR"):
            continue                              # these act on the axis; their tests are above
        probe.error = 0
        probe.handle(cmd)
        assert probe.error != 2, cmd


def test_e816_every_listed_command_is_served():
    sim = PIE816Sim()
    listed = [line.strip() for line in sim.handle("HLP?").split(" \n")[1:-1]]
    for cmd in listed:
        if cmd == "#24":
            continue
        sim.error = 0
        sim.handle(cmd + ("" if cmd.endswith("?") else " A1" if cmd in ("MOV", "MVR", "SVO", "SVA", "SVR", "DCO")
                          else " A" if cmd == "SCH" else " 115200" if cmd == "BDR" else " 4"))
        assert sim.error != 2, cmd
