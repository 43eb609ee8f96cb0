"""The bench's instruments, opened from a checked bench file through the driver registry.

Roles (``[roles]``) map what a protocol asks for (``stage``, ``force``) to an instrument; a
protocol asks for a role together with the capability it needs (``role("stage", Positioner)``).
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from capillab import clock
from capillab.drivers.errors import InstrumentError
from capillab.drivers.interfaces import Closeable, Identified, QuietLink, Stoppable

from .bench import BenchConfig, check_bench
from .errors import ConfigError


@dataclass
class StopResult:
    instrument: str
    driver: str
    ok: bool
    detail: str = ""


@runtime_checkable
class SupplyValves(Protocol):
    """A bench that knows which valve shuts each output's supply (``Instruments``; a test's
    fake bench may not)."""

    def supply_valves(self) -> dict[str, str]: ...


class Instruments:
    """Opens every instrument of a bench; ``stop_all()`` stops them by capability and
    ``close()`` closes them all."""

    def __init__(self, bench: BenchConfig | dict, in_process: dict | None = None):
        self.bench = bench if isinstance(bench, BenchConfig) else check_bench(bench)
        self.env = {"in_process": in_process or {}, "load_calibration": _load_calibration}
        self.by_name: dict[str, object] = {}
        self.roles = dict(self.bench.roles)

    @property
    def config(self) -> dict:
        return self.bench.raw

    def connect(self) -> None:
        """Open instruments in dependency order (a beam after its sensor)."""
        pending = dict(self.bench.instruments)
        while pending:
            ready = [n for n, c in pending.items()
                     if all(dict(c)[d] in self.by_name for d in self.bench.specs[n].depends_on)]
            if not ready:
                raise ConfigError(f"instruments {', '.join(pending)}: circular dependency")
            for name in ready:
                cfg = pending.pop(name)
                spec = self.bench.specs[name]
                deps = {d: self.by_name[dict(cfg)[d]] for d in spec.depends_on}
                try:
                    self.by_name[name] = spec.build(cfg, name, deps, self.env)
                except ValueError as exc:
                    raise ConfigError(f"instruments.{name}: {exc}") from None

    def role(self, role: str, capability: type | None = None, required: bool = True):
        name = self.bench.instrument_for(role)
        if name is None or name not in self.by_name:
            if required:
                raise ConfigError(f"roles.{role}: the bench has no instrument for role {role!r} "
                                  "(add it under [roles])")
            return None
        inst = self.by_name[name]
        if capability is not None and not isinstance(inst, capability):
            raise ConfigError(f"roles.{role}: instrument {name!r} (driver {self.bench.specs[name].name}) "
                              f"is not a {capability.__name__}")
        return inst

    def describe(self, role: str) -> str:
        """The instrument behind a role and those it reads through: 'force (via beam_sensor)'."""
        name = self.bench.instrument_for(role) or role
        chain, cur = [], name
        while cur in self.bench.specs and self.bench.specs[cur].depends_on:
            cur = dict(self.bench.instruments[cur])[self.bench.specs[cur].depends_on[0]]
            chain.append(cur)
        return name + (f" (via {' -> '.join(chain)})" if chain else "")

    def identities(self) -> dict:
        out = {}
        for name, inst in self.by_name.items():
            if not isinstance(inst, Identified):
                continue
            try:
                out[name] = inst.identity()
            except InstrumentError as exc:
                out[name] = {"error": str(exc)}
        return out

    def stoppable(self) -> list[tuple[str, Stoppable]]:
        """Stoppable instruments in stop order: derived drives, generators, stages, inputs."""
        items = [(n, i) for n, i in self.by_name.items() if isinstance(i, Stoppable)]
        rank = {n: self.bench.specs[n].stop_rank for n in self.by_name}
        return sorted(items, key=lambda ni: 9 if rank.get(ni[0]) is None else rank[ni[0]])

    def supply_valves(self) -> dict[str, str]:
        """Instrument -> the valve that shuts its supply (a flow controller's ``supply_valve``)."""
        out = {}
        for name, cfg in self.bench.instruments.items():
            valve = dict(cfg).get("supply_valve")
            if valve is not None:
                out[name] = valve
        return out

    def check_quiet(self) -> None:
        """Every polled link carries nothing unasked; the first that does raises its
        StaleReply (an InstrumentError). Asked at the end of a run, before the stops, which
        flush whatever is left: a duplicated reply that no later query met is otherwise lost
        silently and the run completes."""
        for inst in self.by_name.values():
            if isinstance(inst, QuietLink):
                inst.check_quiet()

    def stop_all(self) -> list[StopResult]:
        """Stop every Stoppable instrument; never raises. Each result says whether the stop
        was confirmed."""
        results = []
        for name, inst in self.stoppable():
            driver = self.bench.specs[name].name
            try:
                inst.stop()
                results.append(StopResult(name, driver, True))
            except Exception as exc:   # stopping must try every instrument
                results.append(StopResult(name, driver, False, f"{type(exc).__name__}: {exc}"))
        return results

    def reconnect_and_stop(self, name: str, note=None, deadline: float = 3.0,
                           first_wait: float = 0.1) -> list[StopResult]:
        """A lost link: open the instrument again and stop it, attempts until ``deadline`` s,
        the waits between them doubling from ``first_wait`` (at most 1 s). A port that went
        away comes back under its name only after a while (a USB-serial adapter re-enumerates
        in about a second after a hang-up), so attempts packed into the first 0.2 s would
        give up on an output that could still be stopped. Every attempt is reported through
        ``note(kind, detail=...)`` (the run's events)."""

        spec, cfg = self.bench.specs[name], self.bench.instruments[name]
        end = clock.now() + deadline
        last, wait, attempt = "no attempt", first_wait, 0
        while True:
            attempt += 1
            old = self.by_name.get(name)
            if isinstance(old, Closeable):
                with contextlib.suppress(Exception):  # the old link is dead; closing it may fail too
                    old.close()
            try:
                deps = {d: self.by_name[dict(cfg)[d]] for d in spec.depends_on}
                inst = spec.build(cfg, name, deps, self.env)
                self.by_name[name] = inst
                if isinstance(inst, Stoppable):
                    inst.stop()
                if note:
                    note("reconnect", detail=f"{name}: attempt {attempt} reconnected and stopped")
                return ([StopResult(name, spec.name, True, f"reconnected (attempt {attempt})")]
                        + self._restop_derived(name, note))
            except Exception as exc:   # each attempt is reported, then the next one
                last = f"{type(exc).__name__}: {exc}"
                if note:
                    note("reconnect", detail=f"{name}: attempt {attempt} failed: {last}"[:230])
            if clock.now() + wait > end:
                break
            clock.sleep(wait)
            wait = min(2.0 * wait, 1.0)
        return [StopResult(name, spec.name, False,
                           f"link lost, reconnect failed after {attempt} attempts ({last})")]

    def dependents(self, name: str) -> list[str]:
        """The instruments built on ``name`` (a piezo drive on its generator), directly or not,
        in dependency order."""
        out: list[str] = []
        frontier = [name]
        while frontier:
            base = frontier.pop(0)
            for n, cfg in self.bench.instruments.items():
                if n not in out and any(dict(cfg).get(d) == base for d in self.bench.specs[n].depends_on):
                    out.append(n)
                    frontier.append(n)
        return out

    def _restop_derived(self, name: str, note=None) -> list[StopResult]:
        """After ``name`` was reopened: rebuild what is built on it (a derived drive holds the
        old, dead link) on the new instrument and stop it again, so its safe state is confirmed
        through the live link (issue 24: the piezo was reported "may still be outputting")."""
        results = []
        for dep_name in self.dependents(name):
            spec, cfg = self.bench.specs[dep_name], self.bench.instruments[dep_name]
            try:
                deps = {d: self.by_name[dict(cfg)[d]] for d in spec.depends_on}
                inst = spec.build(cfg, dep_name, deps, self.env)
                self.by_name[dep_name] = inst
                if isinstance(inst, Stoppable):
                    inst.stop()
                if note:
                    note("reconnect", detail=f"{dep_name}: rebuilt on the reconnected {name} and stopped")
                results.append(StopResult(dep_name, spec.name, True, f"re-stopped after {name} reconnected"))
            except Exception as exc:   # each derived instrument is reported
                results.append(StopResult(dep_name, spec.name, False,
                                          f"not re-stopped after {name} reconnected: {type(exc).__name__}: {exc}"))
        return results

    def close(self) -> None:
        for inst in reversed(list(self.by_name.values())):
            if isinstance(inst, Closeable):
                with contextlib.suppress(Exception):  # closing must try every instrument
                    inst.close()


def _load_calibration(path: str) -> dict:
    from .settings import load_toml

    return load_toml(path, "calibration file")
