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
datasheet's figure, with its source, where the bench file gives none. Sample inputs (angles,
volume, surface tension, radii, gap) read theirs from the ``[sample]`` table's ``<key>_std``,
else ``SAMPLE_TOLERANCES``.

``propagate`` evaluates a result's formula on ``uncertainties`` numbers (first-order law of
propagation, GUM 5.1.2, its derivatives by automatic differentiation) and reads each input's
sensitivity from them; ``monte_carlo`` propagates through a nonlinear model by drawing the
inputs (GUM Supplement 1, JCGM 101:2008), the sensitivities from a least-squares fit of the
draws, and the variance the linear terms do not explain as its own component.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass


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


def role_name(run, role: str) -> str:
    """The instrument that played ``role`` in the run (its bench file's [roles]; the role's own
    name when the bench file names none)."""
    import tomllib

    try:
        roles = tomllib.loads(str(run.meta("bench_config", "") or "")).get("roles", {})
    except tomllib.TOMLDecodeError:
        roles = {}
    name = roles.get(role, role) if isinstance(roles, dict) else role
    return name if isinstance(name, str) else role


def role_identity(run, role: str) -> dict:
    """The instrument identity the run recorded for ``role`` (its bench file's [roles])."""
    return (run.meta("instruments", {}) or {}).get(role_name(run, role), {}) or {}


def has_identities(run) -> bool:
    """Whether the run file holds its instruments' identities (``instruments``). The session
    writes them as the run file opens; files written before it did held them only from the
    close, so such a file whose writer died has none."""
    return isinstance(run.meta("instruments"), dict)


def instrument_figures(run, role: str) -> tuple[dict, str]:
    """(figures, where) of the instrument behind ``role``: the identity the run recorded as its
    instruments opened (``where`` "identity": what the driver used, a calibration file's figures
    included); in a file without identities, its bench file's ``[instruments.NAME]`` table
    ("bench file": figures as configured, quantities possibly with units, see
    ``bench_quantity``; a calibration file named there was read only as the instruments opened);
    ({}, "none") without either."""
    if has_identities(run):
        return role_identity(run, role), "identity"
    table = bench_instrument(run, role_name(run, role))
    return (table, "bench file") if table else ({}, "none")


def bench_quantity(table: dict, key: str, unit: str) -> float | None:
    """``table[key]`` in SI ``unit``: a number, or a quantity with its unit as a bench file
    gives it ("5 N/m"); None when absent or not a quantity of that unit."""
    from capillab.quantities import parse_quantity

    value = table.get(key)
    if value is None or isinstance(value, bool):
        return None
    try:
        return float(parse_quantity(value, unit, key))
    except (ValueError, TypeError):
        return None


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


def budgets_of(result: dict, units: dict | None = None, prefix: str = "") -> list[dict]:
    """Every budget in an analysis result, one entry per reported number: {"result" (its key,
    with [i] for a per-cycle list, a nested result's dotted: ``evaporation.rate``), "value",
    "std", "unit", "components" (largest first), "advice" (which calibration would shrink the
    std most, or "")}."""
    units = units if units is not None else (result.get("units") or {})
    out = []
    for key, nested in result.items():
        if isinstance(nested, dict) and key != "units":
            out += budgets_of(nested, units, f"{prefix}{key}.")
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
            out.append({"result": prefix + name + (f"[{i}]" if i is not None else ""), "value": v, "std": s,
                        "unit": units.get(name, ""), "components": comps, "advice": _advice(comps)})
    return out


def _advice(comps: list[dict]) -> str:
    for c in comps:                      # largest first: the first one a calibration measures
        proto = calibration_for(c)
        if proto:
            return (f"{proto} would shrink it most: its {c['name']} is {c.get('percent', 0.0):.0f} % of the "
                    "variance")
    return ""


@dataclass(frozen=True)
class Input:
    """One input of a result's formula: ``key`` (its argument name), ``name`` (as the budget
    shows it), ``kind`` ("A" or "B"), ``value``, ``std`` (standard uncertainty), ``source``."""

    key: str
    name: str
    kind: str
    value: float
    std: float
    source: str


def propagate(inputs: list[Input], formula) -> dict[str, tuple[float, float, list[dict]]]:
    """Each output of ``formula`` (given a dict key -> ``uncertainties`` number, it returns a
    dict output name -> number) as (value, combined std, budget largest first). Outputs computed
    from the same inputs share them: their correlation is the one of the formula."""
    from uncertainties import ufloat

    nums = {i.key: ufloat(i.value, abs(i.std), i.key) for i in inputs}
    out = {}
    for name, y in formula(nums).items():
        value = float(getattr(y, "nominal_value", y))
        derivs = getattr(y, "derivatives", {})
        comps = []
        for i in inputs:
            sens = sum(d for var, d in derivs.items() if var is nums[i.key]) if i.std else 0.0
            if i.std and sens:               # an input this output does not depend on is no component
                comps.append(component(i.name, i.kind, i.value, abs(i.std), sens, i.source))
        std, comps = combine(comps)
        out[name] = (value, std, comps)
    return out


def monte_carlo(inputs: list[Input], model, draws: int = 200, seed: int = 0) -> tuple[float, float, list[dict]]:
    """(value at the inputs' values, std, budget) of ``model(**{key: value}) -> float`` for a
    nonlinear model (JCGM 101:2008): ``draws`` normal draws of every input (fixed ``seed``:
    the same run gives the same numbers), the sensitivities the least-squares slopes of the
    output on the inputs, and "model nonlinearity" the residuals' variance about that plane. Draws
    where the model fails (no meniscus, a fold passed) are left out and counted in the budget's
    last component's name."""
    import numpy as np

    rng = np.random.default_rng(seed)
    vary = [i for i in inputs if i.std > 0]
    nominal = {i.key: i.value for i in inputs}
    value = float(model(**nominal))
    X = np.column_stack([rng.normal(i.value, i.std, draws) for i in vary]) if vary else np.zeros((draws, 0))
    ys = np.full(draws, np.nan)
    for n in range(draws):
        try:
            ys[n] = model(**(nominal | {i.key: float(X[n, j]) for j, i in enumerate(vary)}))
        except (ValueError, ArithmeticError, RuntimeError):
            continue
    ok = np.isfinite(ys)
    if ok.sum() < max(10, len(vary) + 3):
        raise ValueError(f"the model failed on {int((~ok).sum())} of {draws} Monte Carlo draws")
    # the inputs standardised (each in its own std): inputs of 1e-20 and of 1 side by side
    # would leave the least-squares problem ill-conditioned
    stds = np.array([i.std for i in vary])
    A = np.column_stack([np.ones(int(ok.sum())), (X[ok] - [i.value for i in vary]) / stds])
    beta, *_ = np.linalg.lstsq(A, ys[ok], rcond=None)
    comps = [component(i.name, i.kind, i.value, i.std, float(beta[j + 1]) / i.std, i.source)
             for j, i in enumerate(vary)]
    # what the straight-line terms leave: the residuals' variance (not the total less the
    # linear terms, which carries the draws' own sampling noise)
    resid = ys[ok] - A @ beta
    rest = float(resid @ resid) / max(int(ok.sum()) - A.shape[1], 1)
    failed = int((~ok).sum())
    comps.append(component(f"model nonlinearity (Monte Carlo, {int(ok.sum())} draws"
                           + (f", {failed} failed" if failed else "") + ")", "B", value,
                           math.sqrt(max(rest, 0.0)), 1.0, f"Monte Carlo residual, seed {seed}"))
    std, comps = combine(comps)
    return value, std, comps


#: the standard uncertainties of the [sample] table's inputs when it gives no ``<key>_std``:
#: (absolute or relative, figure, why). None of them is a measured figure: each names its
#: assumption, and a measured one in the sample table replaces it.
SAMPLE_TOLERANCES = {
    "theta": ("absolute", 2.0, "a sessile-drop contact angle's reproducibility, 2 deg (assumed; water's "
                               "hysteresis alone spans tens of degrees, Lambert 2010 fig. 6.10)"),
    "volume": ("relative", 0.05, "a micro-dispenser's drop volume to 5 % (assumed)"),
    "surface_tension": ("relative", 0.01, "the catalogue's surface tension to 1 % (temperature +-2 K and "
                                          "contamination, assumed)"),
    "radius": ("relative", 0.02, "a machined radius to 2 % (assumed)"),
    "tip_radius": ("relative", 0.10, "an AFM tip's nominal radius to 10 % (assumed; the manufacturer "
                                     "quotes a typical radius)"),
    "gap": ("relative", 0.02, "the set gap to 2 % (assumed)"),
    "viscosity": ("relative", 0.03, "the catalogue's viscosity to 3 % (its temperature dependence over "
                                    "+-1 K, assumed)"),
    "density": ("relative", 0.005, "the catalogue's density to 0.5 % (temperature +-5 K, assumed)"),
    "mass": ("relative", 0.01, "a nominal mass to 1 % (assumed; weighing it gives [sample] <key>_std)"),
    "stiffness": ("relative", 0.05, "a nominal stiffness to 5 % (assumed; its calibration replaces it)"),
}


def sample_input(sample: dict, key: str, name: str, value: float, kind_of: str, scale: float = 1.0) -> Input:
    """The input ``key`` of the [sample] table (its ``value`` in the formula's units, ``scale``
    times the table's): std from ``<key>_std`` when the table gives it, else the tolerance
    ``SAMPLE_TOLERANCES[kind_of]``."""
    given = sample.get(f"{key}_std")
    if isinstance(given, (int, float)) and not isinstance(given, bool) and given >= 0:
        return Input(key, name, "B", value, float(given) * scale, f"[sample] {key}_std")
    mode, fig, why = SAMPLE_TOLERANCES[kind_of]
    std = fig * scale if mode == "absolute" else fig * abs(value)
    return Input(key, name, "B", value, std, why)


def memoised(fn):
    """``functools.lru_cache`` for a model's budget: reanalysis of one run, and tests, reuse it."""
    return functools.lru_cache(maxsize=128)(fn)


def versus_model(result: dict, key: str, std_key: str, model_key: str) -> dict:
    """``<key>_vs_model_sigma``: (measured - model) in their combined standard uncertainty,
    sqrt(std^2 + model std^2), per cycle (or per step) when the measurement is a list."""
    model, model_std = result.get(model_key), result.get(f"{model_key}_std")
    values, stds = result.get(key), result.get(std_key)
    if values is None or model is None or model_std is None or stds is None:
        return {}
    one = not isinstance(values, list)
    values, stds = ([values], [stds]) if one else (values, stds)
    models = model if isinstance(model, list) else [model] * len(values)
    m_stds = model_std if isinstance(model_std, list) else [model_std] * len(values)
    sig = [(v - m) / math.hypot(s, ms) if math.hypot(s, ms) > 0 else math.nan
           for v, s, m, ms in zip(values, stds, models, m_stds)]
    return {f"{key}_vs_model_sigma": sig[0] if one else sig}
