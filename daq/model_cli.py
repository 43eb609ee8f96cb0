"""``capillab model NAME ...``: the physics models on their own (issue: analysts sizing a
gripper or predicting a damping time). Options take SI numbers or quantities with units;
gaps can be ``start:stop:count``. JSON: SI values, angles in degrees, and a ``units`` map;
values are plain floats.

Exit codes (issue 10, item 7):
- 2: bad input: an option missing, unreadable (``"9**9 m"``), not finite or out of its range
  (``--volume=-1e-12``, an angle beyond 180 deg); one line naming the option;
- 0: results, including the gaps where a non-pinned meniscus has ruptured (``ruptured: true``,
  force 0: the bridge is gone). A rupture is reported only where the branch of solutions is
  seen to end (``nonpinned.force_distance``);
- 1: the value asked for does not exist or was not found: a pinned bridge that cannot span
  the gap asked for (no solution), or a solver that did not converge (never shown as a
  rupture); one line saying which.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from capillab.analysis import pinned
from capillab.analysis.errors import ModelError, NoSolution
from capillab.analysis.liquids import liquid as find_liquid
from capillab.quantities import check_range

from .errors import ConfigError
from .quantity_text import format_number, format_value
from .units import parse_angle, parse_quantity, parse_range

_LAZY = ("axial_dynamics", "closed_form", "lateral", "nonpinned")


def __getattr__(name):
    """The scipy-backed models load with the command that needs them (start-up time); as
    attributes of this module they stay reachable (``model_cli.nonpinned``)."""
    if name in _LAZY:
        import importlib

        module = importlib.import_module(f"capillab.analysis.{name}")
        globals()[name] = module
        return module
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _opt(name: str) -> str:
    return f"--{name.replace('_', '-')}"


def _checked(name: str, v: float, unit: str, bounds: dict[str, float]) -> float:
    reason = check_range(v, unit, **bounds)
    if reason:
        raise ConfigError(f"{_opt(name)} {reason}")
    return v


def _q(args: argparse.Namespace, name: str, unit: str, **bounds: float) -> float:
    """A required option as a finite SI float within ``bounds`` (gt, ge, lt, le); a missing
    or bad one is a ConfigError (exit 2, one line naming the option)."""
    value = _optional_q(args, name, unit, **bounds)
    if value is None:
        raise ConfigError(f"model {args.model}: {_opt(name)} is required")
    return value


def _optional_q(args: argparse.Namespace, name: str, unit: str, **bounds: float) -> float | None:
    """An optional option as :func:`_q` reads it, or None when it was not given (the caller
    supplies the model's default)."""
    value = getattr(args, name)
    if value is None:
        return None
    return _checked(name, parse_quantity(value, unit, _opt(name)), unit, bounds)


def _gamma(args):
    if args.surface_tension is not None:
        return _q(args, "surface_tension", "N/m", gt=0)
    if getattr(args, "liquid", None):
        return find_liquid(args.liquid).surface_tension
    raise ConfigError(f"model {args.model}: give --surface-tension or --liquid")


def _liquid_prop(args, name, attr, unit):
    if getattr(args, name, None) is not None:
        return _q(args, name, unit, gt=0)
    if getattr(args, "liquid", None):
        return getattr(find_liquid(args.liquid), attr)
    raise ConfigError(f"model {args.model}: give --{name} or --liquid")


def _angle_rad(args, name, default=None, high=180.0):
    """A contact angle (0 to 180 deg, or to ``high``) or a half-angle, in radians."""
    value = getattr(args, name)
    if value is None:
        if default is None:
            raise ConfigError(f"model {args.model}: {_opt(name)} is required")
        return math.radians(default)
    deg = parse_angle(value, _opt(name))
    if not 0 <= deg <= high or (high < 180 and not 0 < deg < high):
        raise ConfigError(f"{_opt(name)} must lie between 0 and {high:g} deg, got {deg:g} deg")
    return math.radians(deg)


def _gaps(args, positive=False):
    gaps = parse_range(args.gap, "m", "--gap")
    for g in gaps:
        _checked("gap", g, "m", {"gt": 0} if positive else {"ge": 0})
    return gaps


def _pinned(func, *a):
    """A pinned-bridge model at valid inputs: its ModelError means no bridge spans the gap."""
    try:
        return func(*a)
    except ModelError as exc:
        if exc.kind != "input":
            raise
        raise NoSolution(str(exc)) from None


def _collapse(rows: list[dict], units: dict) -> dict:
    out: dict
    out = dict(rows[0]) if len(rows) == 1 else {k: [r.get(k) for r in rows] for k in rows[0]}
    out["units"] = units
    return out


def model_bridge(args) -> dict:
    R = _q(args, "radius", "m", gt=0)
    V = _q(args, "volume", "m^3", gt=0)
    g = _gamma(args)
    rows = []
    for h in _gaps(args, positive=True):
        sol = _pinned(pinned.solve_bridge, R, h, V, g)
        k = _pinned(pinned.bridge_stiffness, R, h, V, g)
        try:
            par = pinned.parabolic_force(R, h, V, g)
        except ModelError:
            par = {"force": math.nan, "stiffness": math.nan}
        rows.append({"gap": h, "force": sol.force, "laplace_force": sol.laplace_force,
                     "tension_force": sol.tension_force, "pressure": sol.pressure, "stiffness": k,
                     "neck_radius": sol.neck_radius, "contact_angle": math.degrees(sol.contact_angle),
                     "parabolic_force": par["force"], "parabolic_stiffness": par["stiffness"]})
    return _collapse(rows, {"gap": "m", "force": "N", "laplace_force": "N", "tension_force": "N",
                            "pressure": "Pa", "stiffness": "N/m", "neck_radius": "m",
                            "contact_angle": "deg", "parabolic_force": "N", "parabolic_stiffness": "N/m"})


def model_sphere_plane(args) -> dict:
    from capillab.analysis import closed_form, nonpinned

    R = _q(args, "radius", "m", gt=0)
    V = _q(args, "volume", "m^3", gt=0)
    g = _gamma(args)
    t1 = _angle_rad(args, "angle_sphere")
    t2 = _angle_rad(args, "angle_plane", default=math.degrees(t1))
    sphere = nonpinned.Sphere(R)
    gaps = _gaps(args)
    sols = nonpinned.force_distance(sphere, gaps, V, g, t1, t2)
    rows = []
    isr = closed_form.israelachvili_force(R, g, t1, t2)
    for d, sol in zip(gaps, sols):
        if sol is None:
            rows.append({"gap": d, "force": 0.0, "laplace_force": 0.0, "tension_force": 0.0,
                         "pressure": math.nan, "wetting_radius": math.nan, "filling_angle": math.nan,
                         "israelachvili_force": isr, "ruptured": True})
            continue
        rows.append({"gap": d, "force": sol.force, "laplace_force": sol.laplace_force,
                     "tension_force": sol.tension_force, "pressure": sol.pressure,
                     "wetting_radius": sol.wetting_radius_solid,
                     "filling_angle": math.degrees(sol.filling_angle),
                     "israelachvili_force": isr, "ruptured": False})
    return _collapse(rows, {"gap": "m", "force": "N", "laplace_force": "N", "tension_force": "N",
                            "pressure": "Pa", "wetting_radius": "m", "filling_angle": "deg",
                            "israelachvili_force": "N"})


def model_pair(args) -> dict:
    """Capillary force between two grains (analysis.pair_forces; Lambert 2010 eq. 6.13 for
    ``--law soulie``): --radius, --radius2 (default: --radius), --volume, --angle-sphere (both
    grains), --surface-tension or --liquid, --gap (a range allowed)."""
    from capillab.analysis.pair_forces import MODELS as LAWS
    from capillab.analysis.pair_forces import pair_forces

    law = args.law or "soulie"
    if law not in LAWS:
        raise ConfigError(f"--law must be one of {', '.join(LAWS)}, got {law!r}")
    r1 = _q(args, "radius", "m", gt=0)
    r2 = _q(args, "radius2", "m", gt=0) if args.radius2 is not None else r1
    V = _q(args, "volume", "m^3", gt=0)
    g = _gamma(args)
    theta = _angle_rad(args, "angle_sphere", default=0.0, high=89.9)
    gaps = np.asarray(_gaps(args), dtype=float)
    out = pair_forces(r1, r2, gaps, V, theta, g, model=law)
    rows = [{"gap": float(d), "force": float(f), "rupture_distance": float(dr), "bonded": bool(b), "law": law}
            for d, f, dr, b in zip(gaps, out.force, np.broadcast_to(out.rupture_distance, gaps.shape), out.bonded)]
    return _collapse(rows, {"gap": "m", "force": "N", "rupture_distance": "m"})


def model_soulie(args) -> dict:
    """Soulie's empirical law (Lambert 2010, eq. 6.13): ``model pair --law soulie``."""
    args.law = "soulie"
    return model_pair(args)


def _solids(args):
    from capillab.analysis import nonpinned

    kind = args.solid or "sphere"
    if kind == "sphere":
        upper = nonpinned.Sphere(_q(args, "radius", "m", gt=0))
    elif kind == "cone":
        upper = nonpinned.Cone(_angle_rad(args, "half_angle", high=90))
    elif kind == "truncated-cone":
        upper = nonpinned.TruncatedCone(_angle_rad(args, "half_angle", high=90),
                                        _q(args, "tip_radius", "m", gt=0))
    elif kind == "plane":
        upper = nonpinned.FlatPunch(_optional_q(args, "radius", "m", gt=0) or 1e-3)
    else:
        raise ConfigError(f"--solid must be sphere, cone, truncated-cone or plane, got {kind!r}")
    if (args.lower or "plane") == "plane":
        lower = nonpinned.Plane()
    elif args.lower == "cavity":
        lower = nonpinned.ConicalCavity(_angle_rad(args, "cavity_angle", high=90),
                                        _q(args, "cavity_radius", "m", gt=0))
    else:
        raise ConfigError(f"--lower must be plane or cavity, got {args.lower!r}")
    return upper, lower


def model_meniscus(args) -> dict:
    """Any upper solid over a plane or a conical cavity."""
    from capillab.analysis import nonpinned

    upper, lower = _solids(args)
    V = _q(args, "volume", "m^3", gt=0)
    g = _gamma(args)
    t1 = _angle_rad(args, "angle_sphere")
    t2 = _angle_rad(args, "angle_plane", default=math.degrees(t1))
    gaps = _gaps(args)
    sols = nonpinned.force_distance(upper, gaps, V, g, t1, t2, lower=lower)
    rows = []
    for d, sol in zip(gaps, sols):
        if sol is None:
            rows.append({"gap": d, "force": 0.0, "laplace_force": 0.0, "tension_force": 0.0,
                         "pressure": math.nan, "wetting_radius": math.nan,
                         "wetting_radius_lower": math.nan, "ruptured": True})
        else:
            rows.append({"gap": d, "force": sol.force, "laplace_force": sol.laplace_force,
                         "tension_force": sol.tension_force, "pressure": sol.pressure,
                         "wetting_radius": sol.wetting_radius_solid,
                         "wetting_radius_lower": sol.wetting_radius_plane, "ruptured": False})
    return _collapse(rows, {"gap": "m", "force": "N", "laplace_force": "N", "tension_force": "N",
                            "pressure": "Pa", "wetting_radius": "m", "wetting_radius_lower": "m"})


def model_lateral_damping(args) -> dict:
    from capillab.analysis import lateral

    a = _q(args, "alpha", "", gt=0)
    m = _q(args, "mass_ratio", "", gt=0)
    res = lateral.damping_time(a, m)
    out = {"alpha": a, "mass_ratio": m, "tau_d": res["tau_d"], "regime": res["regime"],
           "frequency": res["frequency"]}
    if a > 10:
        out["fitted_tau_d"] = lateral.fitted_damping_time(a, m)
    out["units"] = {"tau_d": "1 (units of tau = sqrt(m/k))", "frequency": "rad per tau"}
    return out


def _log_range(text, name):
    """``x`` or ``start:stop:count`` (log-spaced), positive finite numbers."""
    s = str(text)
    parts = s.split(":") if ":" in s else [s]
    if len(parts) not in (1, 3):
        raise ConfigError(f"{_opt(name)} takes a number or start:stop:count, got {s!r}")
    ends = [_checked(name, parse_quantity(p, "", _opt(name)), "", {"gt": 0}) for p in parts[:2]]
    if len(parts) == 1:
        return ends
    try:
        n = int(parts[2])
    except ValueError:
        raise ConfigError(f"{_opt(name)}: count in {s!r} must be an integer") from None
    if not 1 <= n <= 1000:
        raise ConfigError(f"{_opt(name)}: count must lie between 1 and 1000, got {n}")
    return [float(x) for x in np.logspace(math.log10(ends[0]), math.log10(ends[1]), n)]


def model_lateral_map(args) -> dict:
    from capillab.analysis import lateral

    alphas = _log_range(args.alpha, "alpha")
    masses = _log_range(args.mass_ratio, "mass_ratio")
    grid = lateral.damping_map(alphas, masses)
    out = {"alpha": alphas, "mass_ratio": masses, "tau_d": grid.tolist(),
           "units": {"tau_d": "1", "alpha": "1", "mass_ratio": "1"}}
    if args.out:
        if args.out.endswith(".png"):
            try:
                import matplotlib
            except ImportError:
                raise ConfigError("--out FILE.png needs matplotlib (pip install 'capillab[plot]'); "
                                  "a .json FILE needs nothing more") from None

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(figsize=(6, 4.5))
            cs = ax.contour(masses, alphas, grid, levels=[1, 1.5, 2, 3, 5, 10, 20, 40])
            ax.clabel(cs, fmt="%g")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("m~ = 2m / (rho S h)")
            ax.set_ylabel("alpha = 4 nu tau / h^2")
            ax.set_title("tau_d (Lambert 2010, fig. 4.33)")
            fig.tight_layout()
            fig.savefig(args.out, dpi=120)
        else:
            import json

            with open(args.out, "w") as fh:
                json.dump(out, fh)
        out["figure" if args.out.endswith(".png") else "file"] = args.out
    return out


def model_kelvin_voigt(args) -> dict:
    from capillab.analysis import axial_dynamics

    R = _q(args, "radius", "m", gt=0)
    V = _q(args, "volume", "m^3", gt=0)
    g = _gamma(args)
    mu = _liquid_prop(args, "viscosity", "viscosity", "Pa*s")
    rho = _liquid_prop(args, "density", "density", "kg/m^3")
    rows = []
    for h in _gaps(args, positive=True):
        kv = _pinned(axial_dynamics.kelvin_voigt, R, h, V, g, mu, rho)
        rows.append({"gap": h, "stiffness": kv["stiffness"], "damping": kv["damping"], "mass": kv["mass"],
                     "resonance_frequency": kv["resonance_frequency"]})
    return _collapse(rows, {"gap": "m", "stiffness": "N/m", "damping": "N s/m", "mass": "kg",
                            "resonance_frequency": "Hz"})


def model_lateral_stiffness(args) -> dict:
    from capillab.analysis import lateral

    size = _q(args, "size", "m", gt=0)
    g = _gamma(args)
    s = _optional_q(args, "shift", "m") or 0.0
    rows = []
    for h in _gaps(args, positive=True):
        if args.shape == "circle":
            k0 = lateral.circular_lateral_stiffness(size, h, g)
            f = float(lateral.circular_lateral_force(size, h, g, s))
        else:
            k0 = lateral.square_lateral_stiffness(size, h, g, 0.0)
            f = float(lateral.square_lateral_force(size, h, g, s))
        rows.append({"gap": h, "stiffness": k0, "force": f, "shift": s})
    return _collapse(rows, {"gap": "m", "stiffness": "N/m", "force": "N", "shift": "m"})


def _evolver_schedule(args):
    from capillab.analysis import evolver

    levels = 3 if args.levels is None else int(_q(args, "levels", "", ge=2, le=5))
    segments = 8 if args.segments is None else int(_q(args, "segments", "", ge=4, le=64))
    if (args.pad or "circle") == "square":
        segments = max(16, 4 * math.ceil(segments / 4))
    return evolver.Schedule(segments=segments, levels=levels)


def model_lateral(args) -> dict:
    """Lateral force and stiffness of a pinned bridge between two equal pads shifted by s,
    from Surface Evolver minimal surfaces (sec. 4.3.5, figs. 4.29, 4.31), beside the cylinder
    model (4.58, 4.60, 4.61) or the prism model (4.64, 4.65)."""
    from capillab.analysis import evolver, lateral

    shape = args.pad or "circle"
    if shape not in ("circle", "square"):
        raise ConfigError(f"--pad must be circle or square, got {shape!r}")
    size = _q(args, "radius", "m", gt=0) if shape == "circle" else _q(args, "size", "m", gt=0)
    g = _gamma(args)
    gaps = _gaps(args, positive=True)
    if len(gaps) != 1:
        raise ConfigError("model lateral: --gap takes one value")
    h = gaps[0]
    shifts = parse_range(args.shift or "0", "m", "--shift")
    for s in shifts:
        _checked("shift", s, "m", {"ge": 0, "le": 2 * size})
    pad = evolver.Pad(shape, size)
    V = _optional_q(args, "volume", "m^3", gt=0) or pad.area * h
    cache = None if args.no_cache else evolver.default_cache_dir()
    rows = evolver.lateral_sweep(pad, h, g, shifts, V, _evolver_schedule(args), cache_dir=cache)
    out = []
    for r in rows:
        s = r["shift"]
        if shape == "circle":
            model_f = float(lateral.circular_lateral_force(size, h, g, s))
            lin_f = -math.pi * size * g * s / h                              # (4.60)
            model_k = lateral.circular_lateral_stiffness(size, h, g)        # (4.61)
        else:
            model_f = float(lateral.square_lateral_force(size, h, g, s))    # (4.64)
            lin_f = -2 * size * g * s / h
            model_k = lateral.square_lateral_stiffness(size, h, g, s)       # (4.65)
        out.append({"shift": s, "force": r["force"], "force_uncertainty": r["force_u"],
                    "stiffness": r["stiffness"], "stiffness_uncertainty": r["stiffness_u"],
                    "mesh_force": r["mesh_force"], "model_force": model_f, "linear_force": lin_f,
                    "model_stiffness": model_k, "pressure": r["pressure"],
                    "seconds": r["seconds"], "cached": r["cached"]})
    res = _collapse(out, {"shift": "m", "force": "N", "force_uncertainty": "N", "stiffness": "N/m",
                          "stiffness_uncertainty": "N/m", "mesh_force": "N", "model_force": "N",
                          "linear_force": "N", "model_stiffness": "N/m", "pressure": "Pa",
                          "seconds": "s"})
    res.update({"pad": shape, "size": size, "gap": h, "volume": V, "surface_tension": g})
    res["units"].update({"size": "m", "gap": "m", "volume": "m^3", "surface_tension": "N/m"})
    return res


def _lateral_table(res: dict) -> str:
    """The lateral model as a table: uN, N/m, um."""
    keys = ("shift", "force", "force_uncertainty", "stiffness", "stiffness_uncertainty",
            "mesh_force", "model_force", "linear_force", "model_stiffness")
    rows = [dict(zip(keys, vals)) for vals in zip(*[res[k] if isinstance(res[k], list) else [res[k]]
                                                      for k in keys])]
    circle = res["pad"] == "circle"
    what = (f"circular pads R = {res['size'] * 1e6:g} um" if circle
            else f"square pads c = {res['size'] * 1e6:g} um")
    lines = [f"Surface Evolver, pinned bridge between {what}, gap {res['gap'] * 1e6:g} um, "
             f"gamma {res['surface_tension']:g} N/m, volume {res['volume'] * 1e12:.4g} nL",
             f"forces oppose the shift; model: {'eq. 4.58 / 4.60 / 4.61' if circle else 'eq. 4.64 / linear / 4.65'}",
             f"{'shift':>8} {'Evolver force':>22} {'stiffness':>20} {'model F':>10} "
             f"{'linear F':>10} {'model k':>9}",
             f"{'um':>8} {'uN':>22} {'N/m':>20} {'uN':>10} {'uN':>10} {'N/m':>9}"]
    for r in rows:
        lines.append(f"{r['shift'] * 1e6:8.2f} {r['force'] * 1e6:12.4f} +- {r['force_uncertainty'] * 1e6:<7.2g}"
                     f" {r['stiffness']:10.4f} +- {r['stiffness_uncertainty']:<7.2g}"
                     f" {r['model_force'] * 1e6 + 0.0:10.4f} {r['linear_force'] * 1e6 + 0.0:10.4f}"
                     f" {r['model_stiffness']:9.4f}")
    lines.append("uncertainties: Richardson extrapolation over the refinement levels "
                 "(discretisation only)")
    return "\n".join(lines)


def _tilted_inputs(args):
    """The tilted-tip model's inputs: the tip, tilts (rad), humidities (fractions), the liquid's
    surface tension and molar volume, the temperature, the separation and the plane's angle."""
    from capillab.analysis import evolver
    from capillab.analysis.nano import CUTOFF, WATER_MOLAR_MASS

    if (args.liquid or "water") != "water":
        raise ConfigError(f"model tilted: --liquid must be water (the condensing vapour), got {args.liquid!r}")
    liq = find_liquid("water")
    g = _q(args, "surface_tension", "N/m", gt=0) if args.surface_tension is not None else liq.surface_tension
    a = _q(args, "radius", "m", gt=0)
    c = _optional_q(args, "axial", "m", gt=0) or a
    theta = parse_angle(args.angle_sphere, "--angle-sphere") if args.angle_sphere is not None else 0.0
    if not 0 <= theta < 90:
        raise ConfigError(f"--angle-sphere must lie in [0, 90) deg for a tip, got {theta:g} deg")
    tip = evolver.Tip(a, c, math.radians(theta))
    # the Evolver plane needs a contact angle above 0; the axisymmetric cross-check converges
    # from about 10 deg on this thin meniscus (its meridian meets a 0 deg plane tangentially)
    plane = _angle_rad(args, "angle_plane", default=10.0, high=89.9)
    tilts = parse_range(args.tilt or "0", "", "--tilt")
    bias = parse_angle(args.bias, "--bias") if args.bias is not None else None
    for u in tilts + ([max(tilts) + bias] if bias is not None else []):
        if not 0 <= u < 45:
            raise ConfigError(f"--tilt (with --bias) must lie in [0, 45) deg, got {u:g} deg")
    rh = parse_range(args.humidity or "50:85:3", "", "--humidity")
    for x in rh:
        _checked("humidity", x, "", {"gt": 0, "lt": 100})
    T = _optional_q(args, "temperature", "K", gt=0) or 293.15
    sep = _optional_q(args, "separation", "m", ge=0)
    return (tip, [math.radians(u) for u in tilts], [x / 100 for x in rh], g, WATER_MOLAR_MASS / liq.density,
            T, CUTOFF if sep is None else sep, plane, bias)


def model_tilted(args) -> dict:
    """Capillary pull-off force of a tilted sphere or ellipsoidal tip over a plane with a
    Kelvin-radius meniscus, against tilt and humidity, from Surface Evolver (Lambert 2010 sec.
    4.4.1, figs. 4.41-4.42), its slope dF/dRH per tilt (and at tilt + --bias, the seed's 4 deg
    bias curve), and the untilted point by the axisymmetric Laplace solver (analysis.nonpinned)."""
    from capillab.analysis import evolver
    from capillab.analysis.closed_form import kelvin_radius

    tip, tilts, rh, g, vm, T, sep, plane, bias = _tilted_inputs(args)
    rks = [kelvin_radius(g, vm, T, x) for x in rh]
    cache = None if args.no_cache else evolver.default_cache_dir()
    sched = evolver.Schedule(segments=8 if args.segments is None else int(_q(args, "segments", "", ge=4, le=64)),
                             levels=2 if args.levels is None else int(_q(args, "levels", "", ge=2, le=5)),
                             tolerance=1e-8, hessian_steps=10)

    def sweep(u):
        return evolver.kelvin_pull_off(tip, u, rh, rks, g, sep, plane, sched, cache_dir=cache)

    rows = [sweep(u) for u in tilts]
    axi = []
    for rk in rks:
        try:
            axi.append(evolver.axisymmetric_kelvin_force(tip, rk, g, sep, plane)["force"])
        except ModelError:
            axi.append(math.nan)
    ok = [i for i, f in enumerate(axi) if math.isfinite(f)]
    axi_slope = (float(np.polyfit([rh[i] for i in ok], [axi[i] for i in ok], 1)[0]) if len(ok) > 1
                 else math.nan)
    out = {"tilt": [math.degrees(r["tilt"]) for r in rows], "humidity": rh,
           "pull_off_force": [r["pull_off_force"] for r in rows],
           "pull_off_force_uncertainty": [r["pull_off_force_uncertainty"] for r in rows],
           "slope": [r["slope"] for r in rows], "slope_uncertainty": [r["slope_uncertainty"] for r in rows],
           "axisymmetric_pull_off_force": axi, "axisymmetric_slope": axi_slope,
           "kelvin_radius": rks, "radial": tip.radial, "axial": tip.axial,
           "tip_angle": math.degrees(tip.contact_angle), "plane_angle": math.degrees(plane),
           "separation": sep, "temperature": T, "surface_tension": g,
           "seconds": sum(r["seconds"] for r in rows), "cached": sum(r["cached"] for r in rows)}
    units = {"tilt": "deg", "humidity": "1", "pull_off_force": "N", "pull_off_force_uncertainty": "N",
             "slope": "N per unit RH", "slope_uncertainty": "N per unit RH", "axisymmetric_pull_off_force": "N",
             "axisymmetric_slope": "N per unit RH", "kelvin_radius": "m", "radial": "m", "axial": "m",
             "tip_angle": "deg", "plane_angle": "deg", "separation": "m", "temperature": "K",
             "surface_tension": "N/m", "seconds": "s"}
    if bias is not None:
        biased = [sweep(u + math.radians(bias)) for u in tilts]
        out.update({"bias": bias, "bias_slope": [r["slope"] for r in biased],
                    "bias_slope_uncertainty": [r["slope_uncertainty"] for r in biased]})
        out["seconds"] += sum(r["seconds"] for r in biased)
        out["cached"] += sum(r["cached"] for r in biased)
        units.update({"bias": "deg", "bias_slope": "N per unit RH", "bias_slope_uncertainty": "N per unit RH"})
    out["units"] = units
    return out


def _tilted_table(res: dict) -> str:
    """The tilted-tip model as a table: nN, nN per % RH."""
    rh = res["humidity"]
    tip = (f"sphere R = {res['radial'] * 1e9:g} nm" if res["radial"] == res["axial"] else
           f"ellipsoid a = {res['radial'] * 1e9:g} nm, c = {res['axial'] * 1e9:g} nm "
           f"(apex {res['radial'] ** 2 / res['axial'] * 1e9:.4g} nm)")
    lines = [f"Surface Evolver, Kelvin meniscus under a tilted {tip} (Lambert 2010 sec. 4.4.1, fig. 4.42)",
             f"contact angles tip {res['tip_angle']:g} deg, plane {res['plane_angle']:g} deg; separation "
             f"{res['separation'] * 1e9:g} nm; {res['temperature']:g} K; capillary part only (no van der Waals)",
             f"{'tilt':>6} " + " ".join(f"{'F @ ' + format(x * 100, 'g') + '% RH':>19}" for x in rh)
             + f" {'slope':>18}" + (f" {'slope @ +' + format(res['bias'], 'g') + ' deg':>18}" if "bias" in res else ""),
             f"{'deg':>6} " + " ".join(f"{'nN':>19}" for _ in rh) + f" {'nN/%':>18}"
             + (f" {'nN/%':>18}" if "bias" in res else "")]
    for i, u in enumerate(res["tilt"]):
        cells = " ".join(f"{f * 1e9:10.2f} +- {e * 1e9:<5.2g}" for f, e in
                         zip(res["pull_off_force"][i], res["pull_off_force_uncertainty"][i]))
        line = f"{u:6.2f} {cells} {res['slope'][i] * 1e7:8.4f} +- {res['slope_uncertainty'][i] * 1e7:<6.2g}"
        if "bias" in res:
            line += f" {res['bias_slope'][i] * 1e7:8.4f} +- {res['bias_slope_uncertainty'][i] * 1e7:<6.2g}"
        lines.append(line)
    axi = " ".join(f"{f * 1e9:19.2f}" for f in res["axisymmetric_pull_off_force"])
    lines.append(f"{'axi':>6} {axi} {res['axisymmetric_slope'] * 1e7:8.4f}   (tilt 0, analysis.nonpinned; nan: "
                 "no solution)")
    lines.append("uncertainties: Richardson extrapolation over the refinement levels (discretisation only); "
                 "the seed: 0.23 nN/% (model), 0.27 +- 0.035 nN/% (measured), fig. 4.41")
    return "\n".join(lines)


MODELS = {
    "bridge": (model_bridge, "pinned bridge between circular pads (exact, parabolic)"),
    "sphere-plane": (model_sphere_plane, "non-pinned meniscus between a sphere and a plane"),
    "meniscus": (model_meniscus, "non-pinned meniscus: sphere, cone, truncated cone or plane over a plane or cavity"),
    "lateral-damping": (model_lateral_damping, "tau_d(alpha, m~) of the lateral chip dynamics"),
    "lateral-map": (model_lateral_map, "the tau_d map over an (alpha, m~) grid"),
    "kelvin-voigt": (model_kelvin_voigt, "axial k, b, m of a pinned bridge"),
    "lateral-stiffness": (model_lateral_stiffness, "lateral stiffness of circular or square pads"),
    "pair": (model_pair, "capillary force between two grains (--law soulie, sphere-sphere, israelachvili, table)"),
    "soulie": (model_soulie, "Soulie's empirical sphere/sphere law (Lambert 2010, eq. 6.13)"),
    "lateral": (model_lateral, "lateral force and stiffness against shift from Surface Evolver "
                               "(circular or square pads)"),
    "lateral-evolver": (model_lateral, "the same as lateral"),
    "tilted": (model_tilted, "pull-off force and its slope against humidity for a tilted sphere or "
                             "ellipsoidal tip, Kelvin meniscus, from Surface Evolver (fig. 4.42)"),
}
TABLES = {"lateral": _lateral_table, "lateral-evolver": _lateral_table, "tilted": _tilted_table}

#: every value option of ``capillab model``: (metavar, help with unit, range and an example)
MODEL_OPTIONS = {
    "radius": ("LENGTH", "sphere or pad radius, m (e.g. 0.5mm); tilted: the tip's radius or radial semi-axis "
                         "(e.g. 450nm); > 0"),
    "gap": ("LENGTH[:STOP:N]", "separation, m: one value or start:stop:count (e.g. 70um:150um:9); >= 0, > 0 "
                               "for pinned bridges"),
    "volume": ("VOLUME", "liquid volume, m^3 (e.g. 0.05uL, \"3.14 nL\"); > 0; lateral: default pad area x gap"),
    "surface-tension": ("TENSION", "surface tension, N/m (e.g. 0.072); > 0; default: the --liquid's"),
    "angle-sphere": ("DEG", "contact angle on the upper solid, degrees, 0-180 (e.g. 30); pair: on both "
                            "grains, below 90; tilted: on the tip, below 90, default 0"),
    "angle-plane": ("DEG", "contact angle on the lower solid, degrees, 0-180; default: --angle-sphere; "
                           "tilted: above 0, below 90, default 10"),
    "alpha": ("ALPHA", "lateral-damping: alpha = 4 nu tau / h^2, dimensionless, > 0 (e.g. 0.18); lateral-map: "
                       "start:stop:count, log-spaced (e.g. 40:4000:16)"),
    "mass-ratio": ("MTILDE", "lateral-damping: m~ = 2 m / (rho S h), dimensionless, > 0 (e.g. 99); lateral-map: "
                             "start:stop:count, log-spaced (e.g. 400:1000:14)"),
    "viscosity": ("PA_S", "kelvin-voigt: dynamic viscosity, Pa*s (e.g. 0.5); default: the --liquid's"),
    "density": ("KG_M3", "kelvin-voigt: density, kg/m^3 (e.g. 970); default: the --liquid's"),
    "size": ("LENGTH", "lateral-stiffness: pad radius (circle) or side (square), m (e.g. 4.7mm); lateral "
                       "--pad square: the pad's side; > 0"),
    "shift": ("LENGTH[:STOP:N]", "lateral shift of the pads, m (e.g. 50um); lateral: start:stop:count "
                                 "(e.g. 0:50um:6); default 0"),
    "liquid": ("NAME", "a liquid by name for surface tension, viscosity and density (water, isopropanol, "
                       "R47V500, ...; docs/guide.md lists them)"),
    "out": ("FILE", "lateral-map: write the map to FILE.png (a figure) or any other name (JSON)"),
    "solid": ("SHAPE", "meniscus: upper solid, sphere | cone | truncated-cone | plane; default sphere"),
    "half-angle": ("DEG", "meniscus --solid cone or truncated-cone: half-angle, degrees, below 90 (e.g. 50)"),
    "tip-radius": ("LENGTH", "meniscus --solid truncated-cone: radius of the flat tip, m (e.g. 20um); > 0"),
    "lower": ("SHAPE", "meniscus: lower solid, plane | cavity; default plane"),
    "cavity-angle": ("DEG", "meniscus --lower cavity: the cavity's half-angle, degrees, below 90 (e.g. 60)"),
    "cavity-radius": ("LENGTH", "meniscus --lower cavity: the cavity's mouth radius, m (e.g. 0.4mm); > 0"),
    "radius2": ("LENGTH", "pair, soulie: the second grain's radius, m (e.g. 0.3mm); default --radius"),
    "law": ("LAW", "pair: soulie | sphere-sphere | israelachvili | table; default soulie"),
    "pad": ("SHAPE", "lateral: pad shape, circle (--radius) or square (--size); default circle"),
    "levels": ("N", "lateral, tilted: Surface Evolver refinement levels for the Richardson extrapolation, 2-5; "
                    "default 3 (lateral), 2 (tilted)"),
    "segments": ("N", "lateral, tilted: segments of the contact line before refinement, 4-64; default 8"),
    "axial": ("LENGTH", "tilted: the tip's axial semi-axis, m (e.g. 1.35um): an ellipsoid of radial semi-axis "
                        "--radius; default --radius (a sphere)"),
    "tilt": ("DEG[:STOP:N]", "tilted: the tip's tilt u, degrees, 0 to 45 (e.g. 0:10:3); default 0"),
    "bias": ("DEG", "tilted: also the slope at each tilt + DEG (the seed's 4 deg bias curve, e.g. 4)"),
    "humidity": ("PERCENT[:STOP:N]", "tilted: relative humidity, percent, between 0 and 100 (e.g. 50:85:3); "
                                     "default 50:85:3"),
    "temperature": ("KELVIN", "tilted: temperature, K (e.g. 293.15); default 293.15"),
    "separation": ("LENGTH", "tilted: tip-plane distance in contact, m (e.g. 0.165nm); >= 0; default the van der "
                             "Waals contact distance 0.165 nm"),
}


def add_parser(sub) -> None:
    m = sub.add_parser("model", help="evaluate a physics model",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Evaluate one model of Lambert 2010, chapter 4, on its own. Lengths, volumes\n"
                                   "and forces take units (100um, 0.05uL, \"0.072 N/m\"); bare numbers are SI;\n"
                                   "angles are degrees.",
                       epilog="models:\n" + "\n".join(f"  {name:<18} {text}" for name, (_, text) in MODELS.items())
                              + "\n\nexample:\n  capillab model sphere-plane --radius 0.5mm --gap 0:100um:5 "
                                "--volume 0.05uL --liquid water --angle-sphere 30")
    m.add_argument("model", choices=sorted(MODELS), metavar="MODEL", help="the model (listed below)")
    for opt, (metavar, text) in MODEL_OPTIONS.items():
        m.add_argument(f"--{opt}", metavar=metavar, help=text)
    m.add_argument("--shape", choices=["circle", "square"], default="circle",
                   help="lateral-stiffness: pad shape, circle (--size is the radius) or square (--size is "
                        "the side); default circle")
    m.add_argument("--json", action="store_true", help="print the result as JSON (SI values, a units map)")
    m.add_argument("--no-cache", action="store_true",
                   help="lateral, tilted: do not read or write the Surface Evolver result cache")
    m.set_defaults(func=run_model)


def run_model(args) -> int:
    from .output import print_json

    func, _ = MODELS[args.model]
    if args.model in ("bridge", "sphere-plane", "meniscus", "kelvin-voigt", "lateral-stiffness", "pair",
                      "soulie", "lateral", "lateral-evolver") and args.gap is None:
        raise ConfigError(f"model {args.model}: --gap is required")
    if args.model in ("lateral-damping", "lateral-map") and (args.alpha is None or args.mass_ratio is None):
        raise ConfigError(f"model {args.model}: --alpha and --mass-ratio are required")
    try:
        from .output import plain

        result = plain(func(args))
    except ModelError as exc:
        if exc.kind == "input":
            raise ConfigError(f"model {args.model}: {exc}") from None
        what = "no solution" if exc.kind == "no-solution" else "solver failed"
        print(f"capillab: model {args.model}: {what}: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print_json(result)
    elif args.model in TABLES:
        print(TABLES[args.model](result))
    else:
        print(_result_text(result))
    return 0


def _cell(value, unit: str) -> str:
    """One value as people read it (``quantity_text.format_value``); degrees and bare numbers
    to four significant digits."""
    if value is None or isinstance(value, (bool, str, int)):
        return str(value).lower() if isinstance(value, bool) else str(value)
    if unit and unit not in ("deg", "1"):
        return format_value(value, unit)
    return f"{format_number(value)} {unit}".rstrip()


def _grid_text(result: dict, grid: str, units: dict) -> str:
    """A map (``lateral-map``'s tau_d over alpha x mass ratio): one row per value of the first
    axis (the list as long as the grid), one column per value of the second (as long as a row)."""
    values = result[grid]
    units = {k: u for k, u in units.items() if u not in ("", "1")}     # dimensionless: no unit shown
    axes = [k for k in result if k not in ("units", grid) and isinstance(result[k], list)]
    rows_axis = next((k for k in axes if len(result[k]) == len(values)), None)
    cols_axis = next((k for k in axes if k != rows_axis and len(result[k]) == len(values[0])), None)
    head = [f"{grid} ({units.get(grid, '')})".replace(" ()", ""),
            f"{rows_axis} down, {cols_axis} across" if rows_axis and cols_axis else ""]
    cols = [_cell(c, units.get(cols_axis, "")) for c in result[cols_axis]] if cols_axis else []
    body = [[_cell(result[rows_axis][i], units.get(rows_axis, "")) if rows_axis else str(i),
             *(_cell(v, "") for v in row)] for i, row in enumerate(values)]
    table = [["", *cols], *body]
    widths = [max(len(r[j]) for r in table if j < len(r)) for j in range(max(len(r) for r in table))]
    lines = [" ".join(h for h in head if h)]
    lines += ["  ".join(f"{c:>{w}}" for c, w in zip(r, widths)) for r in table]
    return "\n".join(lines)


def _result_text(result: dict) -> str:
    """A model's result: ``key: value`` lines for one point; a sweep (lists) as a table with
    one column per quantity and one row per point."""
    units = result.get("units", {})
    keys = [k for k in result if k != "units"]
    grids = [k for k in keys if isinstance(result[k], list) and result[k] and isinstance(result[k][0], list)]
    if grids:
        return _grid_text(result, grids[0], units)
    sweep = [k for k in keys if isinstance(result[k], list)]
    if not sweep:
        return "\n".join(f"{k:>22}: {_cell(result[k], units.get(k, ''))}" for k in keys)
    lines = [f"{k:>22}: {_cell(result[k], units.get(k, ''))}" for k in keys if k not in sweep]
    rows = [[_cell(result[k][i], units.get(k, "")) for k in sweep] for i in range(len(result[sweep[0]]))]
    widths = [max(len(k), *(len(r[j]) for r in rows)) for j, k in enumerate(sweep)]
    lines.append("  ".join(f"{k:>{w}}" for k, w in zip(sweep, widths)))
    lines += ["  ".join(f"{c:>{w}}" for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)
