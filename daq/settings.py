"""Protocol settings: a schema of typed, unit-aware entries with ranges, filled from a config
file and ``--set key=value`` overrides. Every problem of every layer is reported at once, one
line each with its path (``settings.cycles: must be >= 1, got -3``); the ConfigError carries
the lines in ``problems``."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from capillab.quantities import QuantityError, check_range, did_you_mean, parse_quantity, to_int

from .errors import ConfigError


@dataclass(frozen=True)
class Setting:
    """One protocol setting.

    ``unit`` is the SI unit of a quantity ("" for plain numbers); ``kind`` float, int, bool or
    str. Bounds ``gt``/``ge``/``lt``/``le`` (in ``unit``) apply to numbers, and to every element
    of a str setting that has ``each`` (the unit of the elements of a comma-separated list or a
    ``start:stop:count`` range). ``choices`` lists the allowed values of a str setting.
    Numbers are always finite.
    """

    default: object
    unit: str = ""          # SI unit for quantities; "" for plain numbers
    kind: type = float
    help: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple | None = None
    each: str | None = None
    #: why the upper bound ``le``/``lt`` is what it is (shown by ``capillab protocols NAME``)
    why: str = ""
    #: the role whose instrument's rating bounds this setting (``"stage"``: its maximum
    #: velocity for a speed; ``"force"``: its sensor's rating for a force); None: the role
    #: implied by the unit (see ``RATED_UNITS``), "" for none
    rated_by: str | None = None

    def bounds(self) -> dict:
        return {"gt": self.gt, "ge": self.ge, "lt": self.lt, "le": self.le}

    def upper(self) -> tuple[float, str] | None:
        """The sane upper bound that applies when the setting states none: by its kind and unit
        (``UNIT_LIMITS``, ``COUNT_LIMIT``), with its reason; None when it has its own."""
        if self.le is not None or self.lt is not None or self.choices or self.kind in (bool,):
            return None
        if self.kind is int:
            return COUNT_LIMIT
        unit = self.each if self.kind is str else self.unit
        if unit is None:        # a text setting without elements in a unit (self.unit is text)
            return None
        return UNIT_LIMITS.get(unit, UNIT_LIMITS[""])

    def describe_bound(self) -> str:
        """The upper bound and its reason, in words ("<= 10000: a longer series ...")."""
        unit = f" {self.each if self.each is not None else self.unit}".rstrip()
        if self.le is not None or self.lt is not None:
            sym, b = ("<=", self.le) if self.le is not None else ("<", self.lt)
            text = f"{sym} {b:g}{unit}"
            return f"{text}: {self.why}" if self.why else text
        sane = self.upper()
        return f"<= {sane[0]:g}{unit}: {sane[1]}" if sane else ""

    def describe_range(self) -> str:
        """The allowed values in words (for ``capillab protocols``), "" when unconstrained."""
        if self.choices:
            return "one of " + ", ".join(map(str, self.choices))
        u = f" {self.each if self.each is not None else self.unit}".rstrip()
        parts = [f"{sym} {b:g}" for b, sym in ((self.gt, ">"), (self.ge, ">="), (self.lt, "<"),
                                               (self.le, "<=")) if b is not None]
        return " and ".join(parts) + u if parts else ""


#: an integer setting is a count (cycles, samples, images, steps): beyond this it is a typing
#: slip, and the plan, the memory and the run file all grow with it
COUNT_LIMIT = (100_000, "a larger count is a typing slip: plan, memory and run file grow with it")

#: the sane upper bound of a setting by its SI unit, with the reason, when the setting states
#: none of its own; a rated setting (``RATED_UNITS``) is bounded again by its instrument
UNIT_LIMITS = {
    "s": (86_400.0, "longer than a day is a unit slip; a longer study is a campaign of runs"),
    "m": (0.1, "beyond any stage's travel here (the stage's limits bound positions once open)"),
    "m/s": (0.1, "faster than any stage here; also the stage's maximum velocity (driver table "
                 "or bench file)"),
    "N": (10.0, "beyond any force measured here; also the force sensor's rating"),
    "Hz": (20e6, "the 33500B's sine maximum, beyond any input or source here"),
    "V": (20.0, "the +-10 V inputs and 20 Vpp generators of these benches"),
    "K": (400.0, "a bridge bench runs near room temperature (water boils at 373 K)"),
    "kg": (1.0, "the proof masses here are milligrams to grams"),
    "N/m": (1e6, "stiffer than any beam, flexure or meniscus measured here"),
    "Pa": (1e5, "one atmosphere; a levitator's pressure amplitude is far below"),
    "m^3/s": (1e-3, "60 L/min, beyond the flow controllers here"),
    "": (1e6, "a plain factor this large is a typing slip"),
}

#: unit -> (the role whose instrument rates a setting in that unit, the rating's key)
RATED_UNITS = {"m/s": ("stage", "velocity"), "N": ("force", "force")}


def _check_upper(where: str, spec: Setting, number: float, unit: str, text: str | None = None) -> None:
    """The sane upper bound of ``spec`` (``Setting.upper``): a ConfigError naming it and why."""
    sane = spec.upper()
    if sane is not None and number > sane[0]:
        u = f" {unit}" if unit else ""
        got = text if text is not None else f"{number:g}{u}"
        raise ConfigError(f"{where}: must be <= {sane[0]:g}{u}, got {got} ({sane[1]})")


_RATED_WHAT = {"velocity": "the maximum velocity", "force": "the force rating"}


def rated_problems(schema: dict[str, Setting], settings: dict, roles, rating) -> list[str]:
    """The settings beyond what the instrument they drive can do: a speed beyond its stage's
    maximum velocity, a force beyond its sensor's rating (``RATED_UNITS``, or the setting's
    ``rated_by`` role, several comma-separated: the smallest). ``rating(role, key)`` gives
    ``(value, source)`` or None (bench.BenchConfig.rating); ``roles`` are the protocol's.
    One line each, naming the key, the value and the bound."""
    problems = []
    for key, spec in schema.items():
        value = settings.get(key)
        if spec.unit not in RATED_UNITS or spec.rated_by == "" or not isinstance(value, float):
            continue
        role, what = RATED_UNITS[spec.unit]
        wanted = spec.rated_by.split(",") if spec.rated_by else [role]
        found = [r for r in (rating(name, what) for name in wanted if name in roles) if r is not None]
        if not found:
            continue
        bound, source = min(found)
        if value > bound:
            problems.append(f"settings.{key}: must be <= {bound:g} {spec.unit}, got {value:g} "
                            f"{spec.unit} ({_RATED_WHAT[what]} of {source})")
    return problems


def _check_elements(name: str, spec: Setting, text: str, each: str) -> None:
    """Every element of a comma list or a start:stop:count range, in ``each`` (``spec.each``)."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ConfigError(f"{name}: a range is start:stop:count, got {text!r}")
        try:
            count = to_int(parts[2].strip())
        except QuantityError:
            raise ConfigError(f"{name}: count in {text!r} must be an integer") from None
        if not 1 <= count <= 100_000:
            raise ConfigError(f"{name}: count must lie between 1 and 100000, got {count}")
        items = parts[:2]
    else:
        items = [p for p in text.split(",")]
    for item in items:
        if not item.strip():
            raise ConfigError(f"{name}: empty element in {text!r}")
        try:
            value = parse_quantity(item.strip(), each)
        except QuantityError as exc:
            raise ConfigError(f"{name}: {exc}") from None
        reason = check_range(value, each, **spec.bounds())
        if reason:
            raise ConfigError(f"{name}: {item.strip()!r} {reason}")
        _check_upper(name, spec, value, each, repr(item.strip()))


def parse_setting(name: str, spec: Setting, value, path: str | None = None):
    """``value`` (from TOML or ``--set`` text) as the setting's type, checked against its
    range. Errors are ConfigErrors naming ``path`` (default ``settings.<name>``)."""
    where = path or f"settings.{name}"
    if spec.kind is bool:
        if isinstance(value, bool):
            return value
        text = str(value).strip().lower()
        if text in ("1", "true", "yes", "on"):
            return True
        if text in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"{where}: expected true or false, got {value!r}")
    if spec.kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected text, got {value!r}")
        if spec.choices is not None and value not in spec.choices:
            raise ConfigError(f"{where}: must be one of {', '.join(map(str, spec.choices))}, got "
                              f"{value!r}{did_you_mean(value, spec.choices)}")
        if spec.each is not None:
            _check_elements(where, spec, value, spec.each)
        return value
    try:
        number = to_int(value) if spec.kind is int else parse_quantity(value, spec.unit)
    except QuantityError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    reason = check_range(number, spec.unit, **spec.bounds())
    if reason:
        if spec.why and "<" in reason:
            reason += f" ({spec.why})"
        raise ConfigError(f"{where}: {reason}")
    _check_upper(where, spec, number, spec.unit)
    if spec.choices is not None and number not in spec.choices:
        raise ConfigError(f"{where}: must be one of {', '.join(map(str, spec.choices))}, got {number!r}")
    return number


def _problems(lines: list[str]) -> ConfigError:
    return ConfigError(*lines)


def resolve_settings(schema: dict[str, Setting], *layers: dict, complete: bool = True,
                     names: tuple[str, ...] = ()) -> dict:
    """Defaults, then each layer in order (bench defaults, config file, --set). With
    ``complete=False`` settings still without a value are allowed (an early check of what
    the user gave, before the bench supplies its defaults). All problems of all layers are
    raised at once in one ConfigError (``problems``: one line each). ``names``: where each
    layer's keys come from, as an unknown key's line names it (``protocol`` for a bench
    file's [protocol] table; ``settings`` by default)."""
    out = {k: s.default for k, s in schema.items()}
    problems: list[str] = []
    for i, layer in enumerate(layers):
        where = names[i] if i < len(names) else "settings"
        for key, value in (layer or {}).items():
            if key not in schema:
                problems.append(f"{where}.{key}: unknown setting{did_you_mean(key, schema)}")
                continue
            try:
                out[key] = parse_setting(key, schema[key], value)
            except ConfigError as exc:
                problems.append(str(exc))
    missing = [k for k, v in out.items() if v is None]
    if missing and complete:
        problems.extend(f"settings.{k}: no value (give it in [protocol] of the bench, the "
                        "config file or --set)" for k in missing)
    if problems:
        raise _problems(list(dict.fromkeys(problems)))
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
