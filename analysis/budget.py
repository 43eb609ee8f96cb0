"""GUM uncertainty budgets (JCGM 100:2008) as data.

A budget is the list of a result's components, each a dict:

    {"name", "type" ("A" scatter | "B" tolerance, calibration, sampling limit), "value" (the input's
     value), "std" (the input's standard uncertainty), "sensitivity" (d result / d input),
     "contribution" (|sensitivity| x std, in the result's units), "percent" (its share of the
     combined variance), "source" (calibration file, bench file, datasheet, scatter, sampling)}

``combine`` adds the contributions in quadrature (uncorrelated inputs; the law of propagation
of uncertainty, GUM 5.1.2) and fills the percentages; the result is stored as
``<result>_budget`` next to ``<result>`` and ``<result>_std``.

Nominal inputs read their tolerance from the run's bench file (``bench_instrument``); the
datasheet's figure, with its source, where the bench file gives none.
"""
from __future__ import annotations

import math


def component(name: str, kind: str, value: float, std: float, sensitivity: float, source: str) -> dict:
    std = float(std)
    sensitivity = float(sensitivity)
    return {"name": name, "type": kind, "value": float(value), "std": std, "sensitivity": sensitivity,
            "contribution": abs(sensitivity) * std, "source": source}


def relative(name: str, kind: str, rel_std: float, result: float, source: str, value: float = 1.0,
             power: float = 1.0) -> dict:
    """A component entering as a relative factor: result proportional to input**power; the input's
    relative std ``rel_std`` (its value ``value``, its std ``rel_std * value``)."""
    std = abs(rel_std * value)
    sens = power * result / value if value else 0.0
    return component(name, kind, value, std, sens, source)


def combine(components: list[dict]) -> tuple[float, list[dict]]:
    """The combined standard uncertainty and the components with their percentages, largest first."""
    comps = [c for c in components if math.isfinite(c["contribution"])]
    var = sum(c["contribution"] ** 2 for c in comps)
    for c in comps:
        c["percent"] = 100.0 * c["contribution"] ** 2 / var if var > 0 else 0.0
    comps.sort(key=lambda c: -c["contribution"])
    return math.sqrt(var), comps


def bench_instrument(run, name: str) -> dict:
    """The ``[instruments.NAME]`` table of the run's bench file ({} when absent or unreadable)."""
    import tomllib

    text = run.meta("bench_config", "") or ""
    if not isinstance(text, str):
        return {}
    try:
        return dict(tomllib.loads(text).get("instruments", {}).get(name, {}) or {})
    except tomllib.TOMLDecodeError:
        return {}


#: the camera's pixel size when the bench file gives no pixel_size_tolerance: a lens
#: magnification tolerance of 1 % (relative standard uncertainty, typical of fixed-magnification
#: telecentric lenses; calibrate-camera measures it to ~0.01 %)
CAMERA_PIXEL_SIZE_TOLERANCE = 0.01


def pixel_size_scale(run, instrument: str = "camera") -> tuple[float, str]:
    """The relative standard uncertainty of the camera's pixel size and where it comes from: the
    bench file's ``pixel_size_std`` (a calibrate-camera file's figure copied with its pixel size)
    or ``pixel_size_tolerance`` (relative), else the assumed lens tolerance."""
    cfg = bench_instrument(run, instrument)
    size = cfg.get("pixel_size")
    if isinstance(cfg.get("pixel_size_std"), (int, float)) and isinstance(size, (int, float)) and size > 0:
        return float(cfg["pixel_size_std"]) / float(size), f"bench file [instruments.{instrument}] pixel_size_std"
    if isinstance(cfg.get("pixel_size_tolerance"), (int, float)):
        return float(cfg["pixel_size_tolerance"]), f"bench file [instruments.{instrument}] pixel_size_tolerance"
    return CAMERA_PIXEL_SIZE_TOLERANCE, "assumed lens magnification tolerance (1 %); calibrate-camera measures it"


def role_identity(run, role: str) -> dict:
    """The instrument identity the run recorded for ``role`` (its bench file's [roles])."""
    import tomllib

    try:
        roles = tomllib.loads(str(run.meta("bench_config", "") or "")).get("roles", {})
    except tomllib.TOMLDecodeError:
        roles = {}
    return (run.meta("instruments", {}) or {}).get(roles.get(role, role), {}) or {}


#: which calibration measures an input (a word of the component's name -> the protocol that
#: replaces its tolerance by a measured value and std)
CALIBRATIONS = (
    ("pixel size", "calibrate-camera"), ("beam stiffness", "calibrate-beam"),
    ("force sensor", "calibrate-force-sensor"), ("shuttle stiffness", "calibrate-shuttle"),
    ("k_sh", "calibrate-shuttle"), ("scale", "calibrate-displacement-sensor"),
    ("deflection sensitivity", "calibrate-lever"), ("cantilever stiffness", "calibrate-lever"),
    ("thermal noise", "calibrate-lever"), ("flexure", "calibrate-flexure"), ("play", "calibrate-flexure"),
)


def calibration_for(component: dict) -> str | None:
    """The calibration protocol that would measure this (type B) component's input, if any."""
    if component.get("type") != "B" or str(component.get("source", "")).startswith("calibration file"):
        return None
    name = str(component.get("name", "")).lower()
    return next((proto for word, proto in CALIBRATIONS if word in name), None)


def budgets_of(result: dict) -> list[dict]:
    """Every budget in an analysis result, one entry per reported number: {"result" (its key,
    with [i] for a per-cycle list), "value", "std", "unit", "components" (largest first),
    "advice" (which calibration would shrink the std most, or "")}."""
    units = result.get("units") or {}
    out = []
    for key in result:
        if not key.endswith("_budget"):
            continue
        name = key[: -len("_budget")]
        budget, value, std = result[key], result.get(name), result.get(f"{name}_std")
        rows = [(None, budget, value, std)]
        if isinstance(budget, list) and budget and isinstance(budget[0], list):
            rows = [(i, b, value[i] if isinstance(value, list) and i < len(value) else None,
                     std[i] if isinstance(std, list) and i < len(std) else None) for i, b in enumerate(budget)]
        for i, comps, v, s in rows:
            if not isinstance(comps, list) or not comps or not all(isinstance(c, dict) for c in comps):
                continue
            comps = sorted(comps, key=lambda c: -float(c.get("contribution", 0.0)))
            out.append({"result": name + (f"[{i}]" if i is not None else ""), "value": v, "std": s,
                        "unit": units.get(name, ""), "components": comps, "advice": _advice(comps)})
    return out


def _advice(comps: list[dict]) -> str:
    for c in comps:                      # largest first: the first one a calibration measures
        proto = calibration_for(c)
        if proto:
            return (f"{proto} would shrink it most: its {c['name']} is {c.get('percent', 0.0):.0f} % of the "
                    "variance")
    return ""
