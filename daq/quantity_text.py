"""Quantities as people read them: SI prefixes and uncertainties (``290.1 +- 0.4 uN``).

The one formatter of every number the program prints for people: the command line's tables
and summaries, the events and prompts it logs, the live window and the report. Machine
formats (``--json``, ``--csv``, TOML) keep plain SI floats.
"""
from __future__ import annotations

import math
import re

_PREFIXES = [(1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "u"), (1e-9, "n"),
             (1e-12, "p"), (1e-15, "f")]
#: units that take prefixes; others (deg, N/m, fractions) print as they are
#: the most significant digits any printed value has
MAX_DIGITS = 6
PREFIXABLE = {"N", "m", "s", "V", "A", "Hz", "F", "Pa", "kg", "m^3", "J"}


def format_value(value, units: str = "", std: float | None = None, digits: int = 4) -> str:
    """``value`` (SI, in ``units``) with an SI prefix and ``digits`` significant digits, or
    ``value +- std`` with matching decimals; ``-`` for a missing or non-finite value."""
    if value is None or isinstance(value, bool) or not math.isfinite(float(value)):
        return "-" if not isinstance(value, bool) else str(value).lower()
    x = float(value) + 0.0                     # -0.0 prints as 0
    if std is not None and not math.isfinite(float(std)):
        std = None
    if "/" in units and units.split("/", 1)[0] in PREFIXABLE:
        return _compound(x, units, std, digits)
    if units not in PREFIXABLE or x == 0:
        return _join(x, std, units, digits)
    if units == "s" and abs(x) >= 1e3:       # long durations in hours and days, not ks and Ms
        for k, u in ((86400.0 * 2, "d"), (3600.0, "h")):
            if abs(x) >= k:
                k = 86400.0 if u == "d" else k
                return _join(x / k, None if std is None else std / k, u, digits)
        return _join(x, std, "s", digits)
    if units == "kg":                        # grams read better
        x, units, std = x * 1e3, "g", (None if std is None else std * 1e3)
    if units == "m^3":
        for k, u in ((1e-3, "L"), (1e-6, "mL"), (1e-9, "uL"), (1e-12, "nL"), (1e-15, "pL")):
            if abs(x) >= k:
                return _join(x / k, None if std is None else std / k, u, digits)
        return _join(x, std, "m^3", digits)
    for k, p in _PREFIXES:
        if abs(x) >= k:
            return _join(x / k, None if std is None else std / k, p + units, digits)
    k, p = _PREFIXES[-1]
    return _join(x / k, None if std is None else std / k, p + units, digits)


def _join(x, std, unit, digits) -> str:
    """``value +- std unit``: the std to two significant digits, the value to the same decimal
    (``0.046580 +- 0.000017 N s/m``); far from 1, a shared power of ten
    (``(6.08 +- 0.12)e-13 N/m``)."""
    if std is None or not math.isfinite(std) or std <= 0:
        return f"{x:.{digits}g} {unit}".rstrip()
    exp = int(math.floor(math.log10(abs(x)))) if x != 0 else int(math.floor(math.log10(std)))
    if -3 <= exp < 6:
        decimals = max(0, -int(math.floor(math.log10(std))) + 1)
        # never more than MAX_DIGITS significant digits: a std finer than that is shown as
        # one unit of the last decimal kept (rounded up, never understated)
        decimals = min(decimals, max(0, MAX_DIGITS - 1 - exp))
        std = max(std, 10.0 ** -decimals)
        return f"{x:.{decimals}f} +- {std:.{decimals}f} {unit}".rstrip()
    xs, ss = x / 10.0 ** exp, std / 10.0 ** exp
    decimals = max(0, -int(math.floor(math.log10(ss))) + 1)
    return f"({xs:.{decimals}f} +- {ss:.{decimals}f})e{exp} {unit}".rstrip()


def _compound(x: float, units: str, std, digits: int) -> str:
    """A rate or density (``m/s``, ``m^3/s``, ``N/m``): the prefix on the numerator
    (``200 um/s``, ``16.67 uL/s``)."""
    top, rest = units.split("/", 1)
    if top in ("N", "J") and rest in ("m", "m^2"):
        return _join(x, std, units, digits)   # stiffness and tension read best bare (5.02 N/m)
    text = format_value(x, top, std, digits)
    return f"{text}/{rest}" if text != "-" else text


def format_number(x, digits: int = 4) -> str:
    """A dimensionless number (a ratio, a count), ``digits`` significant digits."""
    if x is None or not math.isfinite(float(x)):
        return "-"
    return f"{float(x) + 0.0:.{digits}g}"


#: a number as the program writes it, bare SI
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
#: units a bare-SI quantity in a text may carry, longest first so ``m^3/s`` wins over ``m``
_UNITS = sorted({*PREFIXABLE, "m/s", "m^3/s", "m/s^2", "N/m", "N s/m", "Hz/s", "V/m", "m/V", "s^-1"},
                key=len, reverse=True)
_UNIT = "(?:" + "|".join(re.escape(u) for u in _UNITS) + r")(?![\w^/])"
_RANGE = re.compile(rf"\[({_NUM}), ({_NUM})\] ({_UNIT})")
_SPAN = re.compile(rf"(?<![\w.])({_NUM})\.\.({_NUM}) ({_UNIT})")
_ONE = re.compile(rf"(?<![\w.])({_NUM}) ({_UNIT})")


def readable(text: str, digits: int = 5) -> str:
    """A free text (an event's detail, a prompt, a reason) with every bare-SI quantity in it
    rewritten by ``format_value``: ``at stage 0.00517949 m`` -> ``at stage 5.1795 mm``,
    ``[-0.000295, 0.000295] N`` -> ``[-295 uN, 295 uN]``, ``0.004699..0.025 m`` ->
    ``4.699 mm..25 mm``. Five digits: a stage position or an event time keeps its
    micrometre or millisecond."""
    def one(v, u):
        return format_value(float(v), u, digits=digits)

    text = _RANGE.sub(lambda m: f"[{one(m[1], m[3])}, {one(m[2], m[3])}]", text)
    text = _SPAN.sub(lambda m: f"{one(m[1], m[3])}..{one(m[2], m[3])}", text)
    return _ONE.sub(lambda m: one(m[1], m[2]), text)
