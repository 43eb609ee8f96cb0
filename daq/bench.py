"""The bench file, checked whole before anything is opened: ``[bench]``, ``[instruments.X]``,
``[roles]``, ``[interlocks.STREAM]``, ``[sample]``, ``[protocol]`` (and ``[faults]`` on a
simulated bench). Every problem is reported at once, one line each with its TOML path.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field

from pydantic import ValidationError

from capillab.drivers import registry
from capillab.quantities import StrictModel, format_errors

from .errors import ConfigError

TOP_LEVEL = ("bench", "instruments", "roles", "interlocks", "sample", "protocol", "faults")


class BenchTable(StrictModel):
    name: str = ""
    simulated: bool = False
    description: str = ""
    seed: int | None = None


class LimitTable(StrictModel):
    min: float | str | None = None
    max: float | str | None = None


@dataclass
class BenchConfig:
    """A checked bench file: the instruments' typed configs and their specs."""

    raw: dict
    instruments: dict = field(default_factory=dict)      # name -> validated config model
    specs: dict = field(default_factory=dict)            # name -> DriverSpec
    roles: dict = field(default_factory=dict)
    sample: dict = field(default_factory=dict)
    protocol: dict = field(default_factory=dict)
    interlocks: dict = field(default_factory=dict)
    simulated: bool = False

    def capabilities(self, name: str) -> tuple[type, ...]:
        return self.specs[name].capabilities

    def instrument_for(self, role: str) -> str | None:
        return self.roles.get(role, role if role in self.instruments else None)

    def ratings_of(self, name: str) -> dict:
        """What instrument ``name`` can do, from its config and its driver's model tables
        (``DriverSpec.ratings``), nothing opened: ``{key: (value, source)}``."""
        spec = self.specs.get(name)
        if spec is None or spec.ratings is None:
            return {}
        return spec.ratings(self.instruments[name], self.ratings_of)

    def rating(self, role: str, key: str) -> tuple[float, str] | None:
        """The rating ``key`` of the instrument in ``role``, its source naming the instrument
        and driver; None when the bench has no such instrument or its driver does not know."""
        name = self.instrument_for(role)
        if name is None:
            return None
        found = self.ratings_of(name).get(key)
        if found is None:
            return None
        return found[0], f"{name} ({self.specs[name].name}): {found[1]}"


def _suggest(word: str, known) -> str:
    near = difflib.get_close_matches(str(word), list(known), n=1)
    return f" (did you mean {near[0]!r}?)" if near else ""


def check_bench(raw: dict) -> BenchConfig:
    """Validate a bench file (a parsed TOML dict); raise ConfigError listing every problem."""
    problems: list[str] = []
    out = BenchConfig(raw=raw)
    for key in raw:
        if key not in TOP_LEVEL:
            problems.append(f"{key}: unknown table{_suggest(key, TOP_LEVEL)}")
    try:
        bench = BenchTable.model_validate(raw.get("bench") or {})
        out.simulated = bench.simulated
    except ValidationError as exc:
        problems += format_errors(exc, "bench", BenchTable)
    insts = raw.get("instruments")
    if not isinstance(insts, dict) or not insts:
        problems.append("instruments: the bench has no [instruments.NAME] tables")
        insts = {}
    for name, table in insts.items():
        path = f"instruments.{name}"
        if not isinstance(table, dict):
            problems.append(f"{path}: must be a table")
            continue
        driver = table.get("driver")
        if driver is None:
            problems.append(f"{path}.driver: missing (one of {', '.join(registry.driver_names())})")
            continue
        try:
            spec = registry.spec(driver)
        except KeyError:
            problems.append(f"{path}.driver: unknown driver {driver!r}"
                            f"{_suggest(driver, registry.driver_names())}")
            continue
        try:
            cfg = spec.config.model_validate(table)
        except ValidationError as exc:
            problems += format_errors(exc, path, spec.config)
            continue
        for dep in spec.depends_on:
            other = dict(cfg)[dep]
            if other == name or other not in insts:
                problems.append(f"{path}.{dep}: must name another instrument of the bench, got {other!r}")
        out.instruments[name], out.specs[name] = cfg, spec
    problems += _check_supply_valves(out, insts)
    roles = raw.get("roles") or {}
    if not isinstance(roles, dict):
        problems.append("roles: must be a table of role = instrument name")
        roles = {}
    for role, name in roles.items():
        if name not in insts:
            problems.append(f"roles.{role}: names unknown instrument {name!r}{_suggest(name, insts)}")
    out.roles = dict(roles)
    limits = raw.get("interlocks") or {}
    for stream, table in limits.items():
        try:
            LimitTable.model_validate(table)
        except ValidationError as exc:
            problems += format_errors(exc, f"interlocks.{stream}", LimitTable)
    out.interlocks = dict(limits)
    if not isinstance(raw.get("protocol", {}), dict):
        problems.append("protocol: must be a table of settings")
    out.protocol = dict(raw.get("protocol") or {})
    try:
        out.sample = _check_sample(raw.get("sample") or {})
    except ConfigError as exc:
        problems += exc.problems
    if problems:
        raise ConfigError(*problems)
    return out


def _check_supply_valves(bench: BenchConfig, tables: dict) -> list[str]:
    """Each ``supply_valve`` (a flow controller's shut-off valve) names another instrument of
    the bench that is a Valve and can be stopped (closed); one whose own table is wrong is
    reported there only."""
    from capillab.drivers.interfaces import Stoppable, Valve

    problems = []
    for name, cfg in bench.instruments.items():
        valve = dict(cfg).get("supply_valve")
        if valve is None or (valve in tables and valve != name and valve not in bench.specs):
            continue
        spec = bench.specs.get(valve)
        if valve == name or spec is None:
            problems.append(f"instruments.{name}.supply_valve: must name another instrument of the bench, "
                            f"got {valve!r}{_suggest(valve, bench.instruments)}")
        elif not {Valve, Stoppable} <= set(spec.capabilities):
            problems.append(f"instruments.{name}.supply_valve: instrument {valve!r} (driver {spec.name}) "
                            "is not a Valve that can be stopped (closed)")
    return problems


def _check_sample(sample: dict) -> dict:
    try:
        from .sample import validate_sample
    except ImportError:            # before the typed [sample] model lands
        return dict(sample)
    return validate_sample(sample)


def check_roles(bench: BenchConfig, roles: dict[str, tuple], optional: dict[str, tuple] | None = None) -> None:
    """Each role a protocol needs is bound to an instrument whose driver provides the
    capabilities it asks for; raise ConfigError naming role, instrument, driver and capability."""
    problems = []
    for role, caps in {**roles, **(optional or {})}.items():
        name = bench.instrument_for(role)
        if name is None:
            if role in roles:
                problems.append(f"roles.{role}: the protocol needs a {role!r} instrument "
                                f"({', '.join(c.__name__ for c in caps)}); add it under [roles]")
            continue
        spec = bench.specs.get(name)
        if spec is None:
            continue
        missing = [c.__name__ for c in caps if c not in spec.capabilities]
        if missing:
            problems.append(f"roles.{role}: instrument {name!r} (driver {spec.name}) is not a "
                            f"{', '.join(missing)}")
    if problems:
        raise ConfigError(*problems)
