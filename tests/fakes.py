"""A fake run context and fake instruments, so a protocol's ``run()`` is unit-tested in
milliseconds, without subprocesses or simulators (run them under the ``simulated_time``
fixture: the protocols wait on ``capillab.clock``, and on the wall clock those waits are real).
The fakes implement the capability
interfaces of drivers/interfaces.py and nothing else."""
from __future__ import annotations

import math

from capillab import clock
from capillab.daq.engine import RunContext
from capillab.daq.errors import RunFailed
from capillab.daq.instruments import StopResult
from capillab.drivers.interfaces import QuietLink


class FakeRecorder:
    IMAGE_LIMIT = 256.0

    def __init__(self):
        self.t0 = clock.now()
        self.samples: dict[str, list] = {}
        self.events: list[tuple] = []

    def clock(self) -> float:
        return clock.now() - self.t0

    def record(self, stream, t, value):
        self.samples.setdefault(stream, []).append((t, value))

    def record_block(self, stream, times, values):
        for t, v in zip(times, values):
            self.record(stream, t, v)

    def record_frame(self, camera, t, image):
        self.samples.setdefault(f"frames/{camera}", []).append((t, image.shape))

    def event(self, kind, t=None, cycle=-1, detail="", value=math.nan, units=""):
        self.events.append((str(kind), cycle, detail, value, units))

    def kinds(self) -> list[str]:
        return [e[0] for e in self.events]


class FakeInstruments:
    """Instruments by role; ``stop_all`` stops whatever has a ``stop``."""

    def __init__(self, **by_role):
        self.by_role = by_role
        self.stops: list[str] = []
        self.valves: dict[str, str] = {}      # output -> its supply valve (a bench's supply_valve)

    def supply_valves(self) -> dict[str, str]:
        return dict(self.valves)

    def role(self, role, capability=None, required=True):
        inst = self.by_role.get(role)
        if inst is None:
            if required:
                raise RunFailed(f"no {role}")
            return None
        if capability is not None:
            assert isinstance(inst, capability), f"{role} is not a {capability.__name__}"
        return inst

    def stoppable(self):
        return [(r, i) for r, i in self.by_role.items() if callable(getattr(i, "stop", None))]

    def check_quiet(self):
        """As Instruments.check_quiet: each polled link's own check."""
        for inst in self.by_role.values():
            if isinstance(inst, QuietLink):
                inst.check_quiet()

    def stop_all(self):
        out = []
        for role, inst in self.stoppable():
            try:
                inst.stop()
                out.append(StopResult(role, type(inst).__name__, True))
            except Exception as exc:
                out.append(StopResult(role, type(inst).__name__, False, str(exc)))
            self.stops.append(role)
        return out

    def describe(self, role):
        return role

    def reconnect_and_stop(self, name, note=None):
        return [StopResult(name, "fake", False, "fake instruments cannot reconnect")]


def fake_context(settings: dict, sample: dict | None = None, **by_role) -> RunContext:
    return RunContext(FakeInstruments(**by_role), FakeRecorder(), settings, sample or {})


class FakeStage:
    """A Positioner moving at its set velocity in simulated time (advanced per query)."""

    name = "fake-stage"

    def __init__(self, position=1e-3, limits=(0.0, 25e-3), dt=1e-3):
        self.pos, self.target, self.v = position, position, 1e-3
        self.lim, self.dt = limits, dt
        self.moves: list[float] = []
        self.stopped = False

    def _advance(self):
        step = self.v * self.dt
        d = self.target - self.pos
        self.pos = self.target if abs(d) <= step else self.pos + math.copysign(step, d)

    def move_to(self, position):
        lo, hi = self.lim
        assert lo <= position <= hi, f"move to {position} outside {self.lim}"
        self.target = position
        self.moves.append(position)

    def position(self):
        self._advance()
        return self.pos

    def on_target(self):
        return self.pos == self.target

    def set_velocity(self, velocity):
        assert velocity > 0
        self.v = velocity

    def limits(self):
        return self.lim

    def halt(self):
        self.target = self.pos

    def stop(self):
        self.target = self.pos
        self.stopped = True


class FakeForce:
    """A ForceSensor whose force is a function of the stage position."""

    name = "fake-force"

    def __init__(self, stage, law):
        self.stage, self.law = stage, law

    def read_force(self):
        return self.law(self.stage.pos)
