"""Quantities given by people: bare numbers are SI, strings may carry units (pint)."""
from __future__ import annotations

from functools import lru_cache

from .errors import ConfigError


@lru_cache(maxsize=1)
def _registry():
    import pint

    return pint.UnitRegistry()


def parse_quantity(value, unit: str, name: str = "value") -> float:
    """``value`` (number or text like '100um', '0.072 N/m', '20 um/s') in SI ``unit``."""
    if isinstance(value, bool):
        raise ConfigError(f"{name}: expected a quantity in {unit}, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    text = str(value).strip()
    try:
        return float(text)
    except ValueError:
        pass
    ureg = _registry()
    try:
        q = ureg.Quantity(text)
    except Exception:
        raise ConfigError(f"{name}: cannot read {text!r} as a quantity in {unit}") from None
    if not hasattr(q, "to"):
        raise ConfigError(f"{name}: cannot read {text!r} as a quantity in {unit}")
    target = ureg.Quantity(1.0, unit) if unit else ureg.Quantity(1.0)
    try:
        if q.dimensionless and not target.dimensionless:
            raise ConfigError(f"{name}: {text!r} has no unit; give it in {unit} or as a bare SI number")
        return float(q.to(target.units).magnitude)
    except ConfigError:
        raise
    except Exception:
        raise ConfigError(f"{name}: {text!r} is not a quantity in {unit}") from None


def parse_angle(value, name: str = "angle") -> float:
    """Angles given by people are in degrees unless they carry a unit; returns degrees."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    text = str(value).strip()
    try:
        return float(text)
    except ValueError:
        return parse_quantity(text, "degree", name)


def parse_range(text: str, unit: str, name: str):
    """``x`` or ``start:stop:count`` (linear) -> list of SI values."""
    import numpy as np

    s = str(text)
    if ":" in s:
        parts = s.split(":")
        if len(parts) != 3:
            raise ConfigError(f"{name}: a range is start:stop:count, got {s!r}")
        start, stop = (parse_quantity(p, unit, name) for p in parts[:2])
        try:
            count = int(parts[2])
        except ValueError:
            raise ConfigError(f"{name}: count in {s!r} must be an integer") from None
        if count < 1:
            raise ConfigError(f"{name}: count must be >= 1")
        return list(np.linspace(start, stop, count))
    return [parse_quantity(s, unit, name)]
