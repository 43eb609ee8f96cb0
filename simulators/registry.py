"""The one registry of simulated benches and single simulated instruments, like the drivers'
(drivers/registry.py): a name -> ``BenchSpec`` (what it is, how it is built, bench or single
instrument). ``open_bench`` starts any of them; ``capillab sim serve``, ``run --sim``,
``check --sim`` and the window's simulated bench all go through it (daq/session.py).

A new simulated bench is one ``register(name, BenchSpec(...))`` beside its world: its builder
takes the ``SimulatedBench`` class and a ``BenchRequest`` and returns the bench (world,
servers, config, in-process instruments).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .bench import BENCHES, INSTRUMENTS, SimulatedBench
from .physics_parts import Parts


@dataclass(frozen=True)
class BenchRequest:
    """What a builder is given: the name asked for (one builder serves related benches), the
    single instrument's ``--listen``, the world's config overrides, the host the servers bind
    (None in-process) and the bench's drawn parts (simulators/physics_parts.py)."""
    name: str
    listen: str | None
    world_config: dict | None
    host: str | None
    parts: Parts


@dataclass(frozen=True)
class BenchSpec:
    """``description``: one line for ``capillab sim list``; ``build(SimulatedBench, request)``;
    ``single``: one instrument served alone (``sim serve NAME --listen``, checked served, not
    in-process), not a bench with roles."""
    description: str
    build: Callable[[type[SimulatedBench], BenchRequest], SimulatedBench]
    single: bool = False


def _balance(b: type[SimulatedBench], r: BenchRequest) -> SimulatedBench:
    from .balance_bench import single

    return single(b, r.listen, r.host, r.parts)


def _granular(b: type[SimulatedBench], r: BenchRequest) -> SimulatedBench:
    from .granular_bench import build

    return build(b, r.host, r.parts)


def _single(b: type[SimulatedBench], r: BenchRequest) -> SimulatedBench:
    return b._single(b._pull_off_world(r.world_config, r.parts), r.name, r.listen, r.host)


_BUILDERS: dict[str, Callable[[type[SimulatedBench], BenchRequest], SimulatedBench]] = {
    "pull-off": lambda b, r: b._pull_off(b._pull_off_world(r.world_config, r.parts), r.host, r.parts),
    "harmonic": lambda b, r: b._harmonic(r.host, r.parts),
    "lateral": lambda b, r: b._lateral(r.host, r.parts, dry=False, world_config=r.world_config),
    "lateral-dry": lambda b, r: b._lateral(r.host, r.parts, dry=True, world_config=r.world_config),
    "camera": lambda b, r: b._camera(r.parts),
    "afm": lambda b, r: b._afm(r.host, r.parts, r.world_config),
    "acoustic": lambda b, r: b._acoustic(r.parts, r.host),
    "capillary-rise": lambda b, r: b._capillary_rise(r.host, r.parts, r.world_config),
    "force-sensor": lambda b, r: b._force_sensor(r.parts),
    "shock": lambda b, r: b._shock(r.host, r.parts, r.name, r.world_config),
    "shock-flexure": lambda b, r: b._shock(r.host, r.parts, r.name, r.world_config),
    "contact-angle-hysteresis": lambda b, r: b._gripper(r.name, r.host, r.parts),
    "gripper-feeding": lambda b, r: b._gripper(r.name, r.host, r.parts),
    "stream": lambda b, r: b._stream(b._pull_off_world(r.world_config, r.parts), r.host),
    "granular-evaporation": _granular,
}

#: every simulated bench and single instrument by name (a bench described in BENCHES without a
#: builder here fails at import, not when first asked for)
REGISTRY: dict[str, BenchSpec] = {
    **{name: BenchSpec(text, _BUILDERS[name]) for name, text in BENCHES.items()},
    **{name: BenchSpec(text, _balance if name == "mettler-balance" else _single, single=True)
       for name, text in INSTRUMENTS.items()},
}


def register(name: str, spec: BenchSpec) -> BenchSpec:
    """Make ``spec`` known as ``name`` (a lab's own simulated bench, or a test's)."""
    REGISTRY[name] = spec
    return spec


def benches() -> dict[str, str]:
    """Bench name -> description (the benches protocols run on)."""
    return {n: s.description for n, s in REGISTRY.items() if not s.single}


def instruments() -> dict[str, str]:
    """Single instrument name -> description."""
    return {n: s.description for n, s in REGISTRY.items() if s.single}


def open_bench(name: str, listen: str | None = None, world_config: dict | None = None,
               host: str = "127.0.0.1", faults: dict | None = None, seed: int | None = None,
               in_process: bool | None = None, speed: float | None = None) -> SimulatedBench:
    """Start the simulated bench or instrument ``name`` (KeyError if there is none).
    ``in_process`` None: a bench in-process on its own simulated clock (``--sim``), a single
    instrument served on the wall clock; the other arguments as ``SimulatedBench.start``'s."""
    spec = REGISTRY[name]
    if in_process is None:
        in_process = not spec.single
    return SimulatedBench.start(name, listen=listen, world_config=world_config, host=host,
                                faults=faults, seed=seed, in_process=in_process, speed=speed)
