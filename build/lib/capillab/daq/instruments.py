"""Bench config -> connected instruments by name, and the roles protocols ask for.

[instruments.NAME] tables name a ``driver`` and its ``url`` (plus driver settings);
[roles] maps the role a protocol asks for (``force``, ``stage``) to an instrument name.
"""
from __future__ import annotations

from capillab.drivers.cantilever import CantileverForceSensor
from capillab.drivers.errors import InstrumentError
from capillab.drivers.keyence_lkg import KeyenceLKG
from capillab.drivers.pi_gcs import PIGCS2
from capillab.drivers.transport import open_transport

from .errors import ConfigError
from .units import parse_quantity

DRIVERS = ("keyence-lkg3000", "keyence-lkg5000", "pi-gcs2", "cantilever")


def validate_bench(config: dict) -> None:
    insts = config.get("instruments")
    if not isinstance(insts, dict) or not insts:
        raise ConfigError("bench config has no [instruments.NAME] tables")
    for name, spec in insts.items():
        if not isinstance(spec, dict):
            raise ConfigError(f"bench config: instruments.{name} must be a table")
        driver = spec.get("driver")
        if driver not in DRIVERS:
            raise ConfigError(f"bench config: instruments.{name}.driver {driver!r} is not one of "
                              f"{', '.join(DRIVERS)}")
        if driver == "cantilever":
            if spec.get("sensor") not in insts:
                raise ConfigError(f"bench config: instruments.{name}.sensor must name another instrument")
            if "stiffness" not in spec:
                raise ConfigError(f"bench config: instruments.{name} needs a stiffness (N/m)")
            parse_quantity(spec["stiffness"], "N/m", f"instruments.{name}.stiffness")
        elif not isinstance(spec.get("url"), str):
            raise ConfigError(f"bench config: instruments.{name} needs a url")
    for role, name in (config.get("roles") or {}).items():
        if name not in insts:
            raise ConfigError(f"bench config: role {role!r} names unknown instrument {name!r}")


class Instruments:
    """Opens every instrument of a bench config; ``close()`` closes them all."""

    def __init__(self, config: dict):
        validate_bench(config)
        self.config = config
        self.by_name: dict[str, object] = {}
        self.roles = dict(config.get("roles") or {})

    def connect(self) -> None:
        insts = self.config["instruments"]
        order = sorted(insts, key=lambda n: insts[n]["driver"] == "cantilever")
        for name in order:
            self.by_name[name] = self._open(name, insts[name])

    def _open(self, name: str, spec: dict):
        driver = spec["driver"]
        if driver == "cantilever":
            return CantileverForceSensor(
                self.by_name[spec["sensor"]], parse_quantity(spec["stiffness"], "N/m", name),
                sign=float(spec.get("sign", 1.0)), name=name,
                stiffness_std=float(spec.get("stiffness_std", 0.0)),
                calibration=str(spec.get("calibration", "")))
        timeout = float(spec.get("timeout", 1.0))
        transport = open_transport(spec["url"], name=name, timeout=timeout)
        try:
            if driver.startswith("keyence"):
                return KeyenceLKG(transport, name=name, variant=driver.split("-")[1],
                                  output=int(spec.get("output", 1)))
            return PIGCS2(transport, name=name, model=str(spec.get("model", "C-863")),
                          axis=spec.get("axis"), address=spec.get("address"),
                          unit_scale=spec.get("unit_scale"))
        except InstrumentError:
            transport.close()
            raise

    def role(self, role: str, required: bool = True):
        name = self.roles.get(role, role if role in self.by_name else None)
        if name is None:
            if required:
                raise ConfigError(f"the bench has no instrument for role {role!r} (add it under [roles])")
            return None
        return self.by_name[name]

    def identities(self) -> dict:
        out = {}
        for name, inst in self.by_name.items():
            try:
                out[name] = inst.identity()
            except InstrumentError as exc:
                out[name] = {"error": str(exc)}
        return out

    def stop_all(self) -> list[str]:
        """Stop every positioner; returns the problems met (never raises)."""
        problems = []
        for name, inst in self.by_name.items():
            if isinstance(inst, PIGCS2):
                try:
                    inst.stop()
                except Exception as exc:   # stopping must try every instrument
                    problems.append(f"{name}: {exc}")
        return problems

    def close(self) -> None:
        for inst in self.by_name.values():
            close = getattr(inst, "close", None)
            if close:
                try:
                    close()
                except Exception:
                    pass
