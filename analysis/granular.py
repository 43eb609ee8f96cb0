"""A slope of partially wet grains drying on a balance (Lambert 2010, sec. 6.8.2, fig. 6.40):
the water content W = m_water / m_grains against time from the weight, its drying curve, the
slope angle against W from the side view, and the failures (a layer falling).

Drying curve (the standard one of a porous bed: a constant-rate period, then a falling-rate
period in which the rate is proportional to the free water content; e.g. Mujumdar, Handbook
of Industrial Drying, 4th ed. 2014, ch. 1):

    W(t) = W0 - r0 t                                    for t <= t_c,
    W(t) = W_e + (W_c - W_e) exp(-(t - t_c) / tau)      for t > t_c,

with W_c = W0 - r0 t_c and tau = (W_c - W_e) / r0 (the rate is continuous at W_c); t from
the wetting. Fitted by least squares (scipy.optimize.least_squares) on (W0, r0, t_c, W_e);
the stds are the fit's (the Jacobian's covariance scaled by the residual variance, type A) and
the balance's zero drift (type B: the fit repeated on W shifted by +- drift_std t / m_grains,
half the difference of the two; a drift is a slope the rate cannot tell from evaporation)
and the one weighing of the grains (the residual scatter, on the offsets W0, W_c, W_e),
added in quadrature; derived quantities by first-order propagation through the covariance.
A run that does not resolve the falling-rate period (shorter than the constant-rate period, or
fewer than three weighings on either side of the kink, a singular fit, or a curve that fits
the weighings no better than a line: the extra-sum-of-squares F-test of the two nested
models, p > 0.001) gets the constant-rate line alone (ordinary least squares, its scatter at
least the quantisation q^2 / 12 of the balance's digit step q, the drift a slope of drift_std /
m_grains), with W_c, t_c, W_e and tau None and a flag; four parameters fitted to a line would
give numbers and stds that mean nothing.

Slope: every frame measured by the image mode ``slope`` (analysis.image.slope); a layer has
fallen between two consecutive good frames when ``slope_change`` says so. The event lies
between the two frames: its time is their midpoint, its std the frame interval / sqrt(12)
(uniform); its W is the drying curve's there, with the curve's std and the rate times the
time's std. Between failures the face stands still: the angle of each such plateau is the mean
of its frames, its std the frames' median std (the frames see the same grains: their fit
errors are not independent, so no 1/sqrt(n)) combined with the scatter of the frames.
"""
from __future__ import annotations

import math

import numpy as np

from .budget import combine, component
from .image.slope import SlopeError, measure_slope, slope_change

W_UNITS = "kg water / kg grains"
PARAMS = ("initial_water_content", "rate_water_content", "critical_time", "equilibrium_water_content")


def drying_curve(t, w0: float, rate: float, t_c: float, w_e: float) -> np.ndarray:
    """W at ``t`` s after wetting (module docstring)."""
    t = np.asarray(t, dtype=float)
    w_c = w0 - rate * t_c
    gap = w_c - w_e
    # W_e at or above W_c is no drying curve; the fit may still try it, so the curve goes on
    # flat at W_c there (its limit as W_e rises to W_c), finite everywhere for the optimiser
    decay = np.exp(-np.maximum(t - t_c, 0.0) * rate / (gap if gap > 0 else 1.0))
    falling = w_e + gap * decay if gap > 0 else np.full_like(t, w_c)
    return np.where(t <= t_c, w0 - rate * t, falling)


def _guess(t, w):
    """A start for the fit: the first fifth's slope; the kink where the line leaves the data."""
    n = max(5, len(t) // 5)
    rate = max(-np.polyfit(t[:n], w[:n], 1)[0], 1e-12)
    best = None
    for t_c in np.linspace(t[0], t[-1], 25)[1:-1]:
        w0 = w[0] + rate * t[0]
        w_c = w0 - rate * t_c
        w_e = min(w[-1], w_c) - 0.1 * abs(w_c - w[-1]) - 1e-6
        r = drying_curve(t, w0, rate, t_c, w_e) - w
        cost = float(r @ r)
        if best is None or cost < best[0]:
            best = (cost, [w0, rate, t_c, w_e])
    return best[1]


def _fit(t, w, start):
    from scipy.optimize import least_squares

    scale = np.array([1e-3, 1e-8, 3600.0, 1e-3])

    def resid(p):
        return drying_curve(t, *(p * scale)) - w
    lo = np.array([0.0, 1e-14, 0.0, -1.0]) / scale
    hi = np.array([1.0, 1.0, 10 * t[-1] + 1.0, 1.0]) / scale
    x0 = np.clip(np.asarray(start) / scale, lo + 1e-9, hi - 1e-9)
    sol = least_squares(resid, x0, bounds=(lo, hi), x_scale="jac", method="trf")
    p = sol.x * scale
    dof = max(len(t) - 4, 1)
    s2 = float(sol.fun @ sol.fun) / dof
    jac = sol.jac / scale[None, :]
    try:
        cov = np.linalg.inv(jac.T @ jac) * s2
    except np.linalg.LinAlgError:
        cov = np.full((4, 4), np.inf)
    return p, cov, math.sqrt(s2)


def _derived(p) -> np.ndarray:
    w0, rate, t_c, w_e = p
    w_c = w0 - rate * t_c
    return np.array([w_c, (w_c - w_e) / rate])


def _line(t, w):
    """W = W0 - r0 t by least squares: (W0, r0), their covariance (type A) and the residual rms."""
    design = np.column_stack([np.ones_like(t), -t])
    coef, *_ = np.linalg.lstsq(design, w, rcond=None)
    resid = design @ coef - w
    s2 = float(resid @ resid) / max(len(t) - 2, 1)
    # a balance shows whole digits: when they hardly change, the scatter seen is not the
    # reading's error; its quantisation (step q, uniform: q^2 / 12) is the least it can be
    steps = np.diff(np.unique(w))
    if not len(steps):
        raise ValueError("the balance read one value throughout: no drying rate can be told from it")
    s2 = max(s2, float(steps.min()) ** 2 / 12)
    return coef, np.linalg.inv(design.T @ design) * s2, math.sqrt(s2)


#: the F-test's p-value under which the whole curve is taken over the constant-rate line
FALLING_RATE_P = 1e-3


def _better_than_line(t, w, p) -> float:
    """The p-value of the F-test of the whole curve (4 parameters) against the line (2): the
    chance that a line's residuals drop as much by adding the kink and the falling rate."""
    from scipy.stats import f as f_dist

    design = np.column_stack([np.ones_like(t), -t])
    coef, *_ = np.linalg.lstsq(design, w, rcond=None)
    rss_line = float(np.sum((design @ coef - w) ** 2))
    rss_full = float(np.sum((drying_curve(t, *p) - w) ** 2))
    dof = len(t) - 4
    if rss_full >= rss_line or dof < 1:
        return 1.0
    if rss_full <= 0.0:
        return 0.0
    return float(f_dist.sf((rss_line - rss_full) / 2 / (rss_full / dof), 2, dof))


def _full_curve(t, w, grain_mass: float, drift_std: float) -> dict | str:
    """The whole drying curve with its budget (module docstring), or why the data cannot tell
    its four parameters apart: the kink not inside the samples with three on each side, or a
    covariance that is not finite and positive."""
    p, cov, rms = _fit(t, w, _guess(t, w))
    better = _better_than_line(t, w, p)
    if better > FALLING_RATE_P:
        return (f"the falling-rate period is not resolved in {t[-1] - t[0]:.4g} s of weighings (the whole "
                f"curve fits them no better than a line: F-test p = {better:.2g})")
    if np.sum(t > p[2]) < 3:
        return f"the falling-rate period is not resolved in {t[-1] - t[0]:.4g} s of weighings"
    if np.sum(t < p[2]) < 3:
        return "no constant-rate period seen (W0 below the critical water content?): the line is a mean rate"
    shift = drift_std * t / grain_mass
    p_hi = _fit(t, w + shift, p)[0]
    p_lo = _fit(t, w - shift, p)[0]
    drift = 0.5 * np.abs(p_hi - p_lo)
    # the grains were weighed once: that weighing's error (the residual scatter of one reading)
    # shifts every W alike, the offsets W0, W_c and W_e with it
    weighing = np.array([rms, 0.0, 0.0, rms])
    cov_total = cov + np.diag(drift ** 2 + weighing ** 2)
    d = _derived(p)
    jac = np.zeros((2, 4))
    for i in range(4):
        step = np.zeros(4)
        step[i] = 1e-6 * max(abs(p[i]), 1e-12)
        jac[:, i] = (_derived(p + step) - _derived(p - step)) / (2 * step[i])
    d_drift = 0.5 * np.abs(_derived(p_hi) - _derived(p_lo))
    with np.errstate(invalid="ignore", over="ignore"):
        d_fit = np.diag(jac @ cov @ jac.T)
    d_weighing = np.array([rms, 0.0])
    d_var = d_fit + d_drift ** 2 + d_weighing ** 2
    variances = np.concatenate([np.diag(cov_total), d_var])
    if not (np.all(np.isfinite(cov_total)) and np.all(np.isfinite(variances)) and np.all(variances > 0)):
        return "the weighings do not tell the drying curve's four parameters apart (a singular fit)"
    out: dict = {"model": "constant rate, then falling rate", "residual_rms": rms}
    parts = [(k, float(p[i]), math.sqrt(cov[i, i]), drift[i], weighing[i]) for i, k in enumerate(PARAMS)]
    parts += [(k, float(d[i]), math.sqrt(d_fit[i]), d_drift[i], d_weighing[i])
              for i, k in enumerate(("critical_water_content", "falling_rate_time_constant"))]
    for key, value, fit_std, drift_part, weighing_part in parts:
        out[key] = value
        out[f"{key}_std"], out[f"{key}_budget"] = _budget(value, fit_std, drift_part, weighing_part, drift_std)
    out["rate"] = float(p[1] * grain_mass)
    out["rate_std"], out["rate_budget"] = _budget(out["rate"], math.sqrt(cov[1, 1]) * grain_mass,
                                                  drift[1] * grain_mass, 0.0, drift_std)
    out["_curve"], out["_params"], out["_covariance"] = drying_curve, p, cov_total
    return out


def _budget(value: float, fit_std: float, drift_part: float, weighing_part: float,
            drift_std: float) -> tuple[float, list[dict]]:
    """A drying-curve result's std and its GUM budget (analysis.budget): the fit's scatter
    (type A), the balance's zero drift and the grains' one weighing (type B), each given as
    its contribution in the result's units."""
    comps = [component("drying-curve fit (the weighings' scatter)", "A", value, fit_std, 1.0, "scatter")]
    if drift_part > 0 and drift_std > 0:
        comps.append(component("balance zero drift (bench balance_drift_std, kg/s)", "B", 0.0, drift_std,
                               drift_part / drift_std, "bench file [protocol] balance_drift_std"))
    if weighing_part > 0:
        comps.append(component("the grains' one weighing (a reading's scatter, in W)", "B", 0.0,
                               weighing_part, 1.0, "scatter"))
    return combine(comps)


def _line_only(t, w, grain_mass: float, drift_std: float) -> dict:
    """The constant-rate line alone, when the falling-rate period is not resolved: W0 and r0
    with the same budget (type A from the line's fit; type B the balance's drift, a slope of
    drift_std / m_grains, and the grains' one weighing on W0); the kink, W_e and tau unknown."""
    (w0, rate), cov, rms = _line(t, w)
    drift = drift_std / grain_mass
    out: dict = {"model": "constant rate only", "residual_rms": rms,
                 "initial_water_content": float(w0), "rate_water_content": float(rate),
                 "rate": float(rate * grain_mass)}
    out["initial_water_content_std"], out["initial_water_content_budget"] = _budget(
        float(w0), math.sqrt(cov[0, 0]), 0.0, rms, drift_std)
    out["rate_water_content_std"], out["rate_water_content_budget"] = _budget(
        float(rate), math.sqrt(cov[1, 1]), drift, 0.0, drift_std)
    out["rate_std"], out["rate_budget"] = _budget(out["rate"], math.sqrt(cov[1, 1]) * grain_mass,
                                                  drift * grain_mass, 0.0, drift_std)
    for k in ("critical_time", "critical_water_content", "equilibrium_water_content", "falling_rate_time_constant"):
        out[k] = out[f"{k}_std"] = None
    cov_total = cov + np.diag([rms ** 2, drift ** 2])
    out["_curve"], out["_params"], out["_covariance"] = _constant_rate, np.array([w0, rate]), cov_total
    return out


def _constant_rate(t, w0: float, rate: float) -> np.ndarray:
    """W at ``t`` s on the constant-rate line W0 - r0 t."""
    return w0 - rate * np.asarray(t, dtype=float)


def fit_drying(t, w, grain_mass: float, drift_std: float = 0.0) -> dict:
    """The drying curve through W(t) (t in s after wetting), with stds (module docstring).
    When the samples do not resolve its falling-rate period (a run shorter than the
    constant-rate period, or too few weighings after the kink), only the constant-rate line
    is fitted, W_c, t_c, W_e and tau are None, and a flag says so."""
    t, w = np.asarray(t, float), np.asarray(w, float)
    ok = np.isfinite(t) & np.isfinite(w)
    t, w = t[ok], w[ok]
    if len(t) < 8:
        raise ValueError(f"only {len(t)} water-content samples: at least 8 are needed for the drying curve")
    out = _full_curve(t, w, grain_mass, drift_std)
    if isinstance(out, str):
        why = out
        out = _line_only(t, w, grain_mass, drift_std)
        out["flags"] = [f"{why}: only the constant-rate line is fitted (W_c, t_c, W_e and tau not determined)"]
    else:
        out["flags"] = []
    out["samples"] = int(len(t))
    return out


def curve_at(fit: dict, t: float) -> tuple[float, float, float]:
    """W, its std and the rate |dW/dt| at ``t`` s after wetting, from a ``fit_drying`` result."""
    curve, p, cov = fit["_curve"], fit["_params"], fit["_covariance"]
    w = float(curve(t, *p))
    grad = np.zeros(len(p))
    for i in range(len(p)):
        step = np.zeros(len(p))
        step[i] = 1e-6 * max(abs(p[i]), 1e-12)
        grad[i] = (curve(t, *(p + step)) - curve(t, *(p - step))) / (2 * step[i])
    h = 1.0
    rate = abs(float(curve(t + h, *p) - curve(t - h, *p))) / (2 * h)
    return w, float(math.sqrt(max(grad @ cov @ grad, 0.0))), rate


def slope_frames(images, times) -> list[dict]:
    """``measure_slope`` of every frame (angles in deg), with its time; a frame the mode
    refuses is kept with ``error``."""
    out = []
    for img, t in zip(images, times):
        try:
            r = measure_slope(img)
        except SlopeError as exc:
            out.append({"time": float(t), "error": str(exc)})
            continue
        r["time"] = float(t)
        out.append(r)
    return out


def failures(measured: list[dict]) -> list[dict]:
    """Layers that fell between consecutive good frames (``slope_change``)."""
    good = [m for m in measured if "error" not in m]
    events = []
    for before, after in zip(good, good[1:]):
        change = slope_change(before, after)
        if change["failed"]:
            dt = after["time"] - before["time"]
            events.append({"time": 0.5 * (before["time"] + after["time"]), "time_std": dt / math.sqrt(12),
                           "after_frame_time": after["time"], "before_frame_time": before["time"],
                           "fallen_area_px2": change["fallen_area_px2"],
                           "angle_before": before["angle"], "angle_after": after["angle"]})
    return events


def plateaus(measured: list[dict], events: list[dict]) -> list[dict]:
    """The slope angle between failures (module docstring)."""
    good = [m for m in measured if "error" not in m]
    cuts = [e["after_frame_time"] for e in events]
    groups: list[list[dict]] = [[] for _ in range(len(cuts) + 1)]
    for m in good:
        groups[sum(1 for c in cuts if m["time"] >= c)].append(m)
    out = []
    for g in groups:
        if not g:
            continue
        angles = np.array([m["angle"] for m in g])
        stds = np.array([m["angle_std"] for m in g])
        scatter = float(np.std(angles, ddof=1)) if len(g) > 1 else 0.0
        out.append({"angle": float(angles.mean()), "angle_std": float(math.hypot(np.median(stds), scatter)),
                    "frames": len(g), "from_time": g[0]["time"], "to_time": g[-1]["time"]})
    return out


def analyze_run(run) -> dict:
    """The drying curve, the angle against W and the failures of a ``granular-evaporation``
    run file (times in s since the wetting, W as a fraction, angles in deg)."""
    from .runfile import read_frames

    wet, grains = run.events_of("wetting"), run.events_of("grain-mass")
    if not wet or not grains:
        raise ValueError("the run has no wetting or grain-mass event: it stopped before drying began")
    t_w, m_g = wet[0].time, float(grains[0].value)
    settings = run.meta("settings", {}) or {}
    drift_std = float(settings.get("balance_drift_std") or 0.0)
    mass = run.streams["mass"]
    keep = mass.time >= t_w
    t = mass.time[keep] - t_w
    w = (mass.value[keep] - m_g) / m_g
    fit = fit_drying(t, w, m_g, drift_std)
    images, times, _ = read_frames(run.path, "camera")
    measured = slope_frames(images, times - t_w)
    events = failures(measured)
    for e in events:
        w_e, w_std, rate = curve_at(fit, e["time"])
        e.update(water_content=w_e, water_content_std=math.hypot(w_std, rate * e["time_std"]))
    steps = plateaus(measured, events)
    for s in steps:
        s["water_content_from"] = curve_at(fit, s["from_time"])[0]
        s["water_content_to"] = curve_at(fit, s["to_time"])[0]
    bad = [m for m in measured if "error" in m]
    flags = list(fit["flags"])
    if bad:
        flags.append(f"{len(bad)} frame(s) the slope mode refused: {bad[0]['error']}")
    evaporation = {k: v for k, v in fit.items() if not k.startswith("_") and k != "flags"}
    return {"grain_mass": m_g, "evaporation": evaporation, "angle_vs_water_content": steps,
            "failures": events, "frames": len(measured), "flags": flags,
            "units": {"grain_mass": "kg", "rate": "kg/s", "rate_water_content": "1/s",
                      "time": "s since wetting", "critical_time": "s since wetting",
                      "from_time": "s since wetting", "to_time": "s since wetting",
                      "after_frame_time": "s since wetting", "before_frame_time": "s since wetting",
                      "falling_rate_time_constant": "s", "angle": "deg", "angle_before": "deg",
                      "angle_after": "deg", "water_content": W_UNITS, "initial_water_content": W_UNITS,
                      "critical_water_content": W_UNITS, "equilibrium_water_content": W_UNITS,
                      "water_content_from": W_UNITS, "water_content_to": W_UNITS, "residual_rms": W_UNITS}}
