"""Printing results: JSON with SI values (NaN and inf become null)."""
from __future__ import annotations

import json
import math
from typing import Any, overload

import numpy as np


def _json_default(o):
    try:
        return float(o)
    except (TypeError, ValueError):
        return str(o)


@overload
def plain(obj: dict) -> dict: ...
@overload
def plain(obj: Any) -> Any: ...
def plain(obj: Any) -> Any:
    """numpy scalars and arrays as plain floats, ints, bools and lists (text prints ``7e-05``,
    never ``np.float64(7e-05)``); NaN stays NaN."""
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


@overload
def clean(obj: dict) -> dict: ...
@overload
def clean(obj: Any) -> Any: ...
def clean(obj: Any) -> Any:
    """``plain``, and NaN/inf (not JSON) become null. One pass over the tree: a result holds
    arrays of thousands of samples, and converting each level again below every parent made
    writing a run's results cost more than analysing it."""
    if isinstance(obj, dict):
        return {k: clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "biu" or (obj.dtype.kind == "f" and np.isfinite(obj).all()):
            return obj.tolist()                  # nothing in it to null: the list as it is
        return clean(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def print_json(obj) -> None:
    print(json.dumps(clean(obj), default=_json_default, indent=2))
