"""Protocol settings: a schema of typed, unit-aware entries, filled from a config file and
``--set key=value`` overrides."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError
from .units import parse_quantity


@dataclass(frozen=True)
class Setting:
    default: object
    unit: str = ""          # SI unit for quantities; "" for plain numbers
    kind: type = float
    help: str = ""


def parse_setting(name: str, spec: Setting, value):
    if spec.kind is bool:
        if isinstance(value, bool):
            return value
        text = str(value).strip().lower()
        if text in ("1", "true", "yes", "on"):
            return True
        if text in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"setting {name}: expected true or false, got {value!r}")
    if spec.kind is int:
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"setting {name}: expected an integer, got {value!r}") from None
        if number != int(number):
            raise ConfigError(f"setting {name}: expected an integer, got {value!r}")
        return int(number)
    if spec.kind is str:
        return str(value)
    return parse_quantity(value, spec.unit, f"setting {name}")


def resolve_settings(schema: dict[str, Setting], *layers: dict, complete: bool = True) -> dict:
    """Defaults, then each layer in order (bench defaults, config file, --set). With
    ``complete=False`` settings still without a value are allowed (an early check of what
    the user gave, before the bench supplies its defaults)."""
    out = {k: s.default for k, s in schema.items()}
    for layer in layers:
        for key, value in (layer or {}).items():
            if key not in schema:
                known = ", ".join(sorted(schema))
                raise ConfigError(f"unknown setting {key!r} (known: {known})")
            out[key] = parse_setting(key, schema[key], value)
    missing = [k for k, v in out.items() if v is None]
    if missing and complete:
        raise ConfigError(f"settings without a value: {', '.join(missing)}")
    return out


def parse_set_options(pairs: list[str]) -> dict:
    out = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise ConfigError(f"--set takes key=value, got {pair!r}")
        key, value = pair.split("=", 1)
        out[key.strip()] = value.strip()
    return out


def load_toml(path: str | Path, what: str) -> dict:
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{what} {p}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {p}: malformed TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{what} {p}: {exc.strerror}") from None
