"""Quantities as people read them: SI prefixes and uncertainties (``290.1 +- 0.4 uN``)."""
from __future__ import annotations

import math

_PREFIXES = [(1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "u"), (1e-9, "n"),
             (1e-12, "p"), (1e-15, "f")]
#: units that take prefixes; others (deg, N/m, fractions) print as they are
PREFIXABLE = {"N", "m", "s", "V", "A", "Hz", "F", "Pa", "kg", "m^3", "J"}


def format_value(value, units: str = "", std: float | None = None, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    x = float(value)
    if units not in PREFIXABLE or x == 0:
        return _join(x, std, units, digits)
    if units == "kg":                        # grams read better
        x, units, std = x * 1e3, "g", (None if std is None else std * 1e3)
    if units == "m^3":
        for k, u in ((1e-9, "uL"), (1e-12, "nL"), (1e-15, "pL")):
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
        return f"{x:.{decimals}f} +- {std:.{decimals}f} {unit}".rstrip()
    xs, ss = x / 10.0 ** exp, std / 10.0 ** exp
    decimals = max(0, -int(math.floor(math.log10(ss))) + 1)
    return f"({xs:.{decimals}f} +- {ss:.{decimals}f})e{exp} {unit}".rstrip()
