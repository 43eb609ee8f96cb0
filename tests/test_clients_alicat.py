"""numat's ``alicat`` FlowController (asyncio) against the simulated Alicat MC, on a pty and over
TCP (simulators.server.PtyServer / TcpServer, the served path). One test per exchange; each runs
its own event loop, as numat's client opens its link inside the loop. Skipped without ``alicat``
(test extra)."""
import asyncio

import pytest

from capillab.simulators.bench import SimulatedBench
from capillab.simulators.humidity_sim import ALICAT_BAUD, AlicatSim, BoxConfig, EnvironmentBox
from capillab.simulators.server import PtyServer, TcpServer

alicat = pytest.importorskip("alicat")


@pytest.fixture(scope="module", params=["pty", "tcp"])
def served(request):
    sim = AlicatSim(EnvironmentBox(BoxConfig()), "wet", "A")
    server = PtyServer(sim) if request.param == "pty" else TcpServer(sim)
    address = server.path if request.param == "pty" else f"{server.host}:{server.port}"
    yield sim, address, request.param
    server.stop()


def run(served, body):
    """Open a FlowController on the served link, run ``body(fc, sim)``, close."""
    sim, address, kind = served

    async def main():
        kwargs = {"baudrate": ALICAT_BAUD} if kind == "pty" else {}
        fc = alicat.FlowController(address, "A", timeout=1.0, **kwargs)
        try:
            return await body(fc, sim)
        finally:
            await fc.close()
            alicat.FlowController.open_ports.pop(address, None)
    return asyncio.run(main())



def test_alicat_starts_and_reads_the_control_point(served):
    async def body(fc, sim):
        state = await fc.get()
        assert fc.control_point == "mass flow"
        assert state["control_point"] == "mass flow"
        assert "AR122" in sim.commands
    run(served, body)


def test_alicat_reads_the_frame(served):
    async def body(fc, sim):
        state = await fc.get()
        assert set(state) >= {"pressure", "temperature", "volumetric_flow", "mass_flow", "setpoint", "gas"}
        assert state["gas"] == sim.gas
        assert state["pressure"] == pytest.approx(14.7, abs=0.1)
    run(served, body)


def test_alicat_sets_the_flow_rate(served):
    async def body(fc, sim):
        await fc.set_flow_rate(0.5)
        assert sim.setpoint == pytest.approx(0.5)
        await asyncio.sleep(0.3)
        state = await fc.get()
        assert state["setpoint"] == pytest.approx(0.5)
        assert state["mass_flow"] == pytest.approx(0.5, abs=0.01)
        await fc.set_flow_rate(0.0)
    run(served, body)


def test_alicat_selects_a_gas(served):
    async def body(fc, sim):
        await fc.set_gas("N2")                        # $$W46=8, then $$R46
        assert sim.gas == "N2"
        assert (await fc.get())["gas"] == "N2"
        await fc.set_gas("Air")
    run(served, body)


def test_alicat_hold_and_cancel(served):
    async def body(fc, sim):
        await fc.hold()                               # $$H: hold at the present position
        assert sim.hold_mode == "position"
        await fc.cancel_hold()
        assert not sim.hold
    run(served, body)


def test_alicat_lock_and_unlock(served):
    async def body(fc, sim):
        await fc.lock()
        assert await fc.is_locked()
        await fc.unlock()
        assert not await fc.is_locked()
    run(served, body)


def test_alicat_firmware(served):
    async def body(fc, sim):
        assert "v" in await fc.get_firmware()
    run(served, body)


def test_alicat_pid_registers(served):
    async def body(fc, sim):
        pid = await fc.get_pid()
        assert pid["loop_type"] == "PD2I"
        await fc.set_pid(p=200, d=4000, i=10)
        pid = await fc.get_pid()
        assert (pid["P"], pid["D"], pid["I"]) == ("200", "4000", "10")
    run(served, body)


def test_alicat_tares(served):
    async def body(fc, sim):
        await fc.tare_volumetric()
        await fc.tare_pressure()
    run(served, body)


def test_alicat_pressure_control_point(served):
    async def body(fc, sim):
        await fc.get()
        await fc._set_control_point("abs pressure")     # W122=34, as set_pressure() does
        assert sim.registers[122] == 34
        await fc._set_control_point("mass flow")
        assert sim.registers[122] == 37
    run(served, body)


def test_alicat_refused_command_answers_question_mark(served):
    async def body(fc, sim):
        with pytest.raises(OSError):
            await fc.get_totalizer_batch()             # no totalizer: '?'
    run(served, body)


def test_bench_prints_the_alicat_factory_baud_rate():
    """Alicat manuals, default connection settings: 19200 baud 8N1."""
    bench = SimulatedBench.start("alicat-mc")
    try:
        url = bench.config["instruments"]["alicat-mc"]["url"]
        assert "baudrate=19200" in url and ALICAT_BAUD == 19200
    finally:
        bench.stop()
