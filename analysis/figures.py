"""Figures of a run, one style for all: matplotlib (Agg), SI units with prefixes in every axis
label. Each function takes a Run (and its results) and returns a matplotlib Figure."""
from __future__ import annotations

import functools
import math

import numpy as np

from . import nonpinned
from .errors import ModelError
from .liquids import liquid
from .model_cache import disk_memo
from .runfile import Run

STYLE = {"figure.figsize": (6.4, 4.0), "figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3,
         "axes.spines.top": False, "axes.spines.right": False, "font.size": 9,
         "legend.frameon": False, "savefig.bbox": "tight"}
PREFIX = {"N": (1e6, "uN"), "m": (1e6, "um"), "s": (1.0, "s"), "V": (1.0, "V"), "N/m": (1.0, "N/m"),
          "Hz": (1.0, "Hz"), "deg": (1.0, "deg")}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(STYLE)
    return plt


def integer_axis(axis) -> None:
    """Ticks on whole numbers only: for counts (cycles, dips, frames)."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def scaled(units: str):
    """(factor, label) turning SI values into the axis's display unit."""
    return PREFIX.get(units, (1.0, units or "1"))


def streams_figure(run: Run):
    plt = _plt()
    n = max(1, len(run.streams))
    fig, axes = plt.subplots(n, 1, figsize=(6.4, 1.8 * n + 0.6), sharex=True, squeeze=False)
    for ax, (name, s) in zip(axes[:, 0], run.streams.items()):
        k, u = scaled(s.units)
        step = max(1, len(s.time) // 20000)          # decimated for display only
        ax.plot(s.time[::step], s.value[::step] * k, lw=0.7)
        ax.set_ylabel(f"{name} ({u})")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{run.protocol}: recorded streams")
    return fig


def pulloff_figures(run: Run, result: dict) -> dict:
    """Force against separation per cycle with the rupture marks and the model's pull-off
    force, and the per-cycle pull-off force against the model."""
    plt = _plt()
    figs = {}
    s = run.streams
    if "force" in s and "stage_position" in s and len(s["force"].time):
        t, f = s["force"].time, s["force"].value
        pos = np.interp(t, s["stage_position"].time, s["stage_position"].value)
        defl = s["deflection"].value if "deflection" in s and len(s["deflection"].value) == len(t) else 0.0
        fig, ax = plt.subplots()
        contacts = result.get("contact_position") or []
        for i, c in enumerate(contacts):
            gap = pos - c - defl
            ev = {e.kind: e.time for e in run.events if e.cycle == i}
            m = (t >= ev.get("retract", t[0])) & (t <= ev.get("retracted", t[-1]))
            ax.plot(gap[m] * 1e6, f[m] * 1e6, lw=0.8, label=f"cycle {i + 1}")
        _pulloff_model_and_points(ax, run, result)
        ax.set_xlabel("separation (um)")
        ax.set_ylabel("force on the gripper (uN)")
        ax.legend()
        ax.set_title("pull-off: force against separation (retracts)")
        figs["force_distance"] = fig
    forces = [x for x in result.get("pull_off_force") or [] if x is not None]
    model = result.get("model_pull_off_force")
    if forces:
        fig, ax = plt.subplots(figsize=(4.2, 4.0))
        cyc_std = _numbers(result.get("pull_off_force_cycle_std"))
        ax.errorbar(range(1, len(forces) + 1), np.array(forces) * 1e6, fmt="o", capsize=3,
                    yerr=None if cyc_std is None or len(cyc_std) != len(forces) else cyc_std * 1e6,
                    label="measured (+- 1 std)")
        if model is not None and math.isfinite(model):
            ax.axhline(model * 1e6, color="k", ls="--", lw=0.8, label="model")
        ax.set_xlabel("cycle")
        integer_axis(ax.xaxis)
        ax.set_ylabel("pull-off force (uN)")
        ax.legend()
        figs["pull_off_vs_model"] = fig
    per_cycle = _pulloff_per_cycle(plt, forces, result)
    if per_cycle is not None:
        figs["pull_off_per_cycle"] = per_cycle
    return figs


def pulloff_model_curve(sample: dict, rupture: float, points: int = 16):
    """(gap, force) of the non-pinned meniscus model (Lambert 2010, sec. 5.2.1 and 5.4: the
    constant-volume bridge between the spherical gripper and the plane, its contact angles
    fixed) from contact to the model's rupture distance, for the recorded ``[sample]``; None
    when the sample lacks the model's inputs or the model does not solve."""
    try:
        key = (float(sample.get("surface_tension") or liquid(sample["liquid"]).surface_tension),
               float(sample["gripper_radius"]), float(sample["volume"]),
               math.radians(float(sample["theta_gripper_deg"])),
               math.radians(float(sample["theta_component_deg"])), float(rupture), int(points))
    except (KeyError, TypeError, ValueError, ModelError):
        return None
    return _meniscus_curve(*key)


@functools.lru_cache(maxsize=32)
def _meniscus_curve(gamma, radius, volume, th1, th2, rupture, points):
    points = _meniscus_points(gamma, radius, volume, th1, th2, rupture, points)
    return None if points is None else (np.array(points[0], float), np.array(points[1], float))


@disk_memo("pull-off-curve", ("capillab.analysis.figures", "capillab.analysis.nonpinned"))
def _meniscus_points(gamma, radius, volume, th1, th2, rupture, points):
    # kept in memory and on disk (analysis/model_cache.py): a campaign's reports, and each
    # process that draws the same sample, share it, and each solve traces the branch
    if not (math.isfinite(rupture) and rupture > 0):
        return None
    gaps = np.linspace(0.0, rupture, points)
    try:
        sols = nonpinned.force_distance(nonpinned.Sphere(radius), gaps, volume, gamma, th1, th2)
    except (ModelError, ValueError):
        return None
    kept = [(float(g), float(sol.force)) for g, sol in zip(gaps, sols) if sol is not None]
    return [[g for g, _ in kept], [f for _, f in kept]] if len(kept) > 2 else None


def _pulloff_model_and_points(ax, run: Run, result: dict) -> None:
    """The model F(d) curve with its rupture distance, and each cycle's measured pull-off
    force (at its separation, +- its std) and rupture distance (+- its std)."""
    rupture = result.get("model_rupture_distance")
    curve = pulloff_model_curve(run.meta("sample", {}) or {},
                                rupture if isinstance(rupture, (int, float)) else math.nan)
    if curve is not None:
        ax.plot(curve[0] * 1e6, curve[1] * 1e6, "k-", lw=1.2, zorder=4,
                label="model F(d), non-pinned meniscus")
        ax.axvline(rupture * 1e6, color="k", ls="--", lw=0.8,
                   label=f"model rupture distance {plus_minus(rupture * 1e6, None)} um")
    f = _numbers(result.get("pull_off_force"))
    d = _numbers(result.get("pull_off_separation"))
    fs = _numbers(result.get("pull_off_force_cycle_std"))
    if f is not None and d is not None and len(f) == len(d):
        ax.errorbar(d * 1e6, -f * 1e6, yerr=None if fs is None or len(fs) != len(f) else fs * 1e6,
                    fmt="o", color="C3", capsize=3, zorder=5, label="measured pull-off force (+- 1 std)")
    r = _numbers(result.get("rupture_distance"))
    rs = _numbers(result.get("rupture_distance_std"))
    if r is not None and rs is not None and len(r) == len(rs):
        ax.errorbar(r * 1e6, np.zeros_like(r), xerr=rs * 1e6, fmt="|", color="C3", ms=10, capsize=3,
                    zorder=5, label="measured rupture distance (+- 1 std)")


def _pulloff_per_cycle(plt, forces, result: dict):
    """Per cycle: the measured pull-off force and the model from that cycle's inputs (camera
    or sample) with its stated std as error bars, against the cycle and against the volume."""
    model = result.get("model_pull_off_force_per_cycle") or []
    model_std = result.get("model_pull_off_force_per_cycle_std") or [math.nan] * len(model)
    volume = result.get("volume") or []
    volume_std = result.get("volume_std") or [math.nan] * len(volume)
    n = min(len(forces), len(model), len(volume))
    if n == 0:
        return None
    f = np.array(forces[:n], float) * 1e6
    m = np.array(model[:n], float) * 1e6
    ms = np.nan_to_num(np.array(model_std[:n], float)) * 1e6
    v = np.array(volume[:n], float) * 1e12                      # m^3 -> nL
    vs = np.nan_to_num(np.array(volume_std[:n], float)) * 1e12
    cyc = np.arange(1, n + 1)
    inputs = result.get("model_inputs", "sample")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8.4, 3.6), sharey=True)
    a1.plot(cyc, f, "o", label="measured")
    a1.errorbar(cyc, m, yerr=ms, fmt="s", mfc="none", capsize=3, label=f"model ({inputs} inputs)")
    a1.set_xlabel("cycle")
    integer_axis(a1.xaxis)
    a1.set_ylabel("pull-off force (uN)")
    a1.legend()
    a2.plot(v, f, "o", label="measured")
    a2.errorbar(v, m, xerr=vs, yerr=ms, fmt="s", mfc="none", capsize=3, label="model")
    a2.set_xlabel("bridge volume (nL)")
    fig.suptitle("pull-off per cycle: measured and model from the measured liquid")
    return fig


def harmonic_figures(run: Run, result: dict) -> dict:
    """Bode plot of the measured transfer function with the fitted and the model Kelvin-Voigt
    responses, G = k + i w b - m w^2 (Lambert 2010, eq. 4.43-4.47)."""
    plt = _plt()
    f = np.asarray(result.get("frequencies") or [], dtype=float)
    if not len(f):
        return {}
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.0))
    a1.errorbar(f, result["gain"], yerr=result.get("gain_std"), fmt="o", ms=4, capsize=3,
                label="measured (+- 1 std)")
    a2.plot(f, result["phase"], "o", ms=4)
    ff = np.logspace(math.log10(f.min()), math.log10(f.max()), 200)
    for key, label, style in (("", "fit", "-"), ("model_", "model", "--")):
        k, b, m = (result.get(f"{key}{q}") for q in ("stiffness", "damping", "mass"))
        if None in (k, b, m):
            continue
        w = 2 * math.pi * ff
        g = k + 1j * w * b - m * w * w
        if key == "":       # the fitted parameters with their stds
            label += ": " + ", ".join(f"{q} {plus_minus(result[q], _std_of(result, q))}"
                                      for q in ("stiffness", "damping", "mass"))
        a1.plot(ff, np.abs(g), style, lw=1, label=label)
        a2.plot(ff, np.degrees(np.angle(g)), style, lw=1)
    a1.set_xscale("log")
    a1.set_yscale("log")
    a1.set_ylabel("|H| (N/m)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.legend(fontsize=7)
    a1.set_title(f"{run.protocol}: transfer function G = k + i w b - m w^2 (SI units)", fontsize=9)
    return {"bode": fig}


def residual_std(x, y, slope: float, intercept: float) -> float:
    """The scatter of points about their fitted line, sqrt(sum r^2 / (n - 2)): each point's
    standard uncertainty (type A, JCGM 100:2008, 4.2) when its own std was not recorded; nan
    with fewer than three points."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 3:
        return math.nan
    r = y - (slope * x + intercept)
    return float(math.sqrt(float(r @ r) / (len(x) - 2)))


def robust_std(residuals) -> float:
    """The standard deviation of the bulk of ``residuals``, 1.4826 x their median absolute
    deviation (consistent with the std for normal scatter; Huber, "Robust Statistics", 1981,
    sec. 5.1), blind to a minority of points far off; nan for fewer than three."""
    r = np.asarray(residuals, float)
    r = r[np.isfinite(r)]
    if len(r) < 3:
        return math.nan
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def lateral_static_figures(run: Run, result: dict) -> dict:
    """The lateral restoring force against the shift of the pads, the fitted line and the
    model force of the cylindrical meniscus between circular pads, F = -gamma R (s / h) I(s / h)
    (Lambert 2010, eq. 4.56-4.60; its slope at s = 0 is k = pi R gamma / h, eq. 4.61)."""
    sh, fo = _numbers(result.get("shift")), _numbers(result.get("force"))
    if sh is None or fo is None or len(sh) != len(fo) or len(sh) < 2:
        return {}
    from .lateral import circular_lateral_force

    plt = _plt()
    fig, ax = plt.subplots()
    k = result.get("lateral_stiffness")
    k_std = result.get("lateral_stiffness_std")
    # the force the shuttle's spring balances: along the shift, its zero the fit's offset b
    b = float(np.mean(fo - k * sh)) if isinstance(k, (int, float)) else 0.0
    sd = residual_std(sh, fo, k, b) if isinstance(k, (int, float)) else math.nan
    ax.errorbar(sh * 1e6, fo * 1e6, yerr=np.full(len(sh), sd * 1e6) if math.isfinite(sd) else None,
                fmt="o", capsize=3, zorder=5, label="measured (+- residual std)")
    span = max(float(np.max(np.abs(sh))), 1e-12)
    ss = np.linspace(float(np.min(sh)) - 0.1 * span, float(np.max(sh)) + 0.1 * span, 60)
    if isinstance(k, (int, float)):
        ax.plot(ss * 1e6, (k * ss + b) * 1e6, "-", lw=1, label=f"fit k = {plus_minus(k, k_std)} N/m")
    sample = run.meta("sample", {}) or {}
    try:
        gamma = liquid(sample["liquid"]).surface_tension
        R, h = float(sample["pad_radius"]), float(sample["gap"])
        fm = -circular_lateral_force(R, h, gamma, ss)       # the meniscus's pull, balanced
        ax.plot(ss * 1e6, (fm + b) * 1e6, "k--", lw=1.2,
                label=f"model eq. 4.58-4.59 (k0 = pi R gamma / h = {math.pi * R * gamma / h:.4g} N/m)")
    except (KeyError, TypeError, ValueError, ModelError):
        pass
    ax.set_xlabel("shift e - x (um)")
    ax.set_ylabel("lateral force (uN)")
    ax.set_title("lateral-static: restoring force against shift", fontsize=9)
    ax.legend(fontsize=7)
    return {"force_shift": fig}


def ringdown_figure(t, x, t0: float, title: str, ylabel: str, scale: float = 1e6):
    """A free decay after ``t0``: the recorded samples (every n-th, +- the fit's residual rms)
    and the fitted A exp(-t/tau) cos(w t + phi) + B (or A exp(-t/tau) + B, whichever fits
    better; analysis/lateral_fit.fit_ringdown, the fit the analysis makes) with its envelope;
    None when it does not fit."""
    from .lateral_fit import _over, _under, fit_ringdown

    m = t >= t0
    if m.sum() < 50:
        return None
    tt, xx = t[m], x[m]
    try:
        fit = fit_ringdown(tt, xx)
    except ValueError:
        return None
    plt = _plt()
    fig, ax = plt.subplots()
    step = max(1, len(tt) // 80)
    rel = tt - tt[0]
    ax.errorbar(tt[::step], xx[::step] * scale, yerr=np.full(len(tt[::step]), fit["rms"] * scale),
                fmt="o", ms=2.5, lw=0.6, capsize=1.5, color="0.35", label="measured (+- fit rms)")
    dense = np.linspace(0.0, rel[-1], 400)
    if fit["form"] == "underdamped":
        y = _under(dense, fit["amplitude"], fit["tau_c"], fit["omega"], fit["phase"], fit["offset"])
    else:
        y = _over(dense, fit["amplitude"], fit["tau_c"], fit["offset"])
    label = f"fit ({fit['form']}), tau = {plus_minus(fit['tau_c'], fit.get('tau_c_std'))} s"
    ax.plot(tt[0] + dense, y * scale, "C1-", lw=1, label=label)
    env = abs(fit["amplitude"]) * np.exp(-dense / fit["tau_c"])
    ax.plot(tt[0] + dense, (fit["offset"] + env) * scale, "k--", lw=0.7, label="envelope")
    ax.plot(tt[0] + dense, (fit["offset"] - env) * scale, "k--", lw=0.7)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return fig


def lateral_dynamic_figures(run: Run, result: dict) -> dict:
    """The shuttle's free decay after the first release with the fitted damped oscillation,
    whose time constant tau_c the analysis averages (Lambert 2010, sec. 4.4.4)."""
    rel = [e.time for e in run.events if e.kind == "release"]
    if "x" not in run.streams or not rel:
        return {}
    s = run.streams["x"]
    ends = [e.time for e in run.events if e.kind == "repeat-end" and e.time > rel[0]]
    m = s.time <= (ends[0] if ends else s.time[-1])
    fig = ringdown_figure(s.time[m], s.value[m], rel[0], "lateral-dynamic: ring-down after release",
                          "shuttle x (um)")
    return {} if fig is None else {"decay": fig}


def shock_absorber_figures(run: Run, result: dict) -> dict:
    """Force against the setting's displacement, load and unload, per direction, with the
    fitted lines (Lambert 2010, figure 5.33: a threshold, then a linear spring)."""
    axes_present = [a for a in ("axial", "radial") if f"characteristic_{a}" in result]
    if not axes_present:
        return {}
    plt = _plt()
    fig, axs = plt.subplots(1, len(axes_present), figsize=(6.4 * len(axes_present) / 1.4, 4.0), squeeze=False)
    for ax, name in zip(axs[0], axes_present):
        c = result[f"characteristic_{name}"]
        ul, fl = np.asarray(c["load_displacement"]), np.asarray(c["load_force"])
        uu, fu = np.asarray(c["unload_displacement"]), np.asarray(c["unload_force"])
        k = c["fit_stiffness"]
        # each branch's points +- their scatter about the branch's fitted line, a robust
        # scale: the points below the threshold are far off the spring line and would swamp it
        sl = robust_std(fl - (c["fit_load"] + k * ul))
        su = robust_std(fu - (c["fit_unload"] + k * uu))
        ax.errorbar(ul * 1e6, fl * 1e3, yerr=np.full(len(ul), np.nan_to_num(sl) * 1e3), fmt="o", ms=3,
                    capsize=2, label="load (+- robust residual std)")
        ax.errorbar(uu * 1e6, fu * 1e3, yerr=np.full(len(uu), np.nan_to_num(su) * 1e3), fmt="s", ms=3,
                    mfc="none", capsize=2, label="unload (+- robust residual std)")
        top = float(max(ul.max(initial=0.0), uu.max(initial=0.0)))
        u = np.linspace(0.0, top, 40)
        threshold = plus_minus(result[f"threshold_force_{name}"] * 1e3,
                               _std_of(result, f"threshold_force_{name}", 1e3))
        ax.plot(u * 1e6, (c["fit_load"] + k * u) * 1e3, "k-", lw=0.8,
                label=f"fit: threshold {threshold} mN, "
                      f"k {plus_minus(k / 1e3, _std_of(result, f'stiffness_{name}', 1e-3))} kN/m")
        ax.plot(u * 1e6, (c["fit_unload"] + k * u) * 1e3, "k--", lw=0.8)
        ax.set_xlabel(f"{name} setting displacement z + a - d (um)")
        ax.set_ylabel("force k d (mN)")
        ax.set_title(name)
        ax.legend(fontsize=7)
    return {"characteristic": fig}


def acoustic_figures(run: Run, result: dict) -> dict:
    """Lambert 2010 figure 5.21: the axial acoustic force F_ac = -F_wire against the sphere
    position z0 with its uncertainty, the model at the measured pressure, the stable positions
    (fitted and model) and the unstable zones the sphere jumped across."""
    z = np.asarray(result.get("position") or [], float)
    f = np.asarray(result.get("acoustic_force") or [], float)
    if not len(z) or len(f) != len(z):
        return {}
    plt = _plt()
    fig, ax = plt.subplots()
    sd = np.asarray(result.get("acoustic_force_std") or np.zeros_like(f), float)
    zones = [(min(a, b), max(a, b)) for a, b in result.get("unstable_zones") or []]
    if zones:       # where no leg found an equilibrium: the jumps' common span (figure 5.20, hatched)
        lo, hi = max(z0 for z0, _ in zones), min(z1 for _, z1 in zones)
        for a, b in ([(lo, hi)] if lo < hi else zones):
            ax.axvspan(a * 1e3, b * 1e3, color="0.88", hatch="//", lw=0, zorder=0,
                       label="unstable (jumped across)" if a == (lo if lo < hi else zones[0][0]) else None)
    zc, fc = result.get("model_curve_position"), result.get("model_curve_force")
    if zc and fc:
        p = result.get("acoustic_pressure", result.get("pressure", math.nan))
        ax.plot(np.asarray(zc) * 1e3, np.asarray(fc) * 1e6, "g.-", ms=2.5, lw=0.8,
                label=f"model (Gor'kov x C(ka)), p = {p:.4g} Pa")
    ax.errorbar(z * 1e3, f * 1e6, yerr=sd * 1e6, fmt="o", mfc="none", color="C0", ms=4, lw=0.8,
                label="measured, F_ac = -F_wire")
    for i, zs in enumerate(result.get("stable_positions") or []):
        ax.axvline(zs * 1e3, color="k", ls="--", lw=0.7, label="stable positions (fit)" if i == 0 else None)
    for i, zs in enumerate(result.get("model_stable_positions") or []):
        ax.axvline(zs * 1e3, color="g", ls=":", lw=0.7, label="pressure nodes (model)" if i == 0 else None)
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("sphere position z0 (mm)")
    ax.set_ylabel("axial acoustic force F_z (uN)")
    ax.set_title("axial acoustic radiation force (Lambert 2010, fig. 5.21)", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return {"acoustic_force": fig}


def capillary_rise_figures(run: Run, result: dict) -> dict:
    """The rise h(t) and the dynamic contact angle theta(t) measured on the images, with their
    stds as error bars, and every fitted dynamic-angle law's h(t) and theta(t) as curves (the
    best by AIC drawn solid), the Jurin height as a line (Lambert 2010, section 2.4: Jurin's law
    h = 2 gamma cos(theta) / (rho g R); the dynamic laws of Hoffman-Voinov-Tanner, Jiang,
    Bracke and Kistler)."""
    t, h = _numbers(result.get("time")), _numbers(result.get("height"))
    if t is None or h is None or len(t) != len(h):
        return {}
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    hs = _numbers(result.get("height_std"))
    a1.errorbar(t, h * 1e3, yerr=None if hs is None else hs * 1e3, fmt="o", ms=2.5, lw=0.6,
                capsize=1.5, color="0.3", label="measured (+- 1 std)")
    th, ths = _numbers(result.get("contact_angle")), _numbers(result.get("contact_angle_std"))
    if th is not None and len(th) == len(t):
        a2.errorbar(t, th, yerr=ths, fmt="o", ms=2.5, lw=0.6, capsize=1.5, color="0.3")
    best = result.get("best_law")
    for i, (name, law) in enumerate((result.get("laws") or {}).items()):
        mh, ma = _numbers(law.get("model_height")), _numbers(law.get("model_contact_angle"))
        # the curves over the (dense) points, the best on top
        style = {"lw": 1.6 if name == best else 0.9, "ls": "-" if name == best else "--",
                 "color": f"C{i}", "zorder": 4 if name == best else 3}
        if mh is not None and len(mh) == len(t):
            a1.plot(t, mh * 1e3, label=f"{name}{' (best, AIC)' if name == best else ''}", **style)
        if ma is not None and len(ma) == len(t):
            a2.plot(t, ma, **style)
    jurin = result.get("jurin_height")
    if isinstance(jurin, (int, float)) and math.isfinite(jurin):
        a1.axhline(jurin * 1e3, color="k", ls=":", lw=0.8, label="Jurin height")
    a1.set_ylabel("height h (mm)")
    a2.set_ylabel("contact angle (deg)")
    a2.set_xlabel("time since contact (s)")
    a1.legend(fontsize=7, loc="lower right")
    a1.set_title("capillary rise: h(t) and theta(t) with the fitted laws", fontsize=9)
    return {"rise": fig}


def _line_figure(title, x, y, xlabel, ylabel, slope, slope_std, label, yerr=None):
    """Measured points against a fitted line through their means, with the line's +- 1 std
    band from the slope's std (calibrations: the points' own stds are not recorded, the
    slope's std carries them)."""
    plt = _plt()
    fig, ax = plt.subplots()
    b = float(np.mean(y) - slope * np.mean(x))
    what = "measured"
    if yerr is None:        # the points' scatter about the line stands for their stds
        sd = residual_std(x, y, slope, b)
        yerr, what = np.full(len(x), np.nan_to_num(sd)), "measured (+- residual std)"
    ax.errorbar(x, y, yerr=yerr, fmt="o", capsize=3, label=what)
    xx = np.linspace(min(0.0, float(np.min(x))), float(np.max(x)), 50)
    ax.plot(xx, slope * xx + b, "-", lw=1, label=label)
    if slope_std and math.isfinite(slope_std):
        lo, hi = (slope - slope_std) * xx + b, (slope + slope_std) * xx + b
        ax.fill_between(xx, lo, hi, alpha=0.25, lw=0, label="+- 1 std of the slope")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return fig


def calibrate_beam_figures(run: Run, result: dict) -> dict:
    """Weight m g against the beam's deflection, and the fitted spring F = k d (Hooke's law;
    the beam as in Lambert 2010, section 6.2, a cantilever force sensor)."""
    m, d = _numbers(result.get("masses")), _numbers(result.get("deflection"))
    k = result.get("stiffness")
    if m is None or d is None or len(m) != len(d) or not isinstance(k, (int, float)):
        return {}
    from .closed_form import G

    # the line in display units: uN against um, so the slope k (N/m) is the same number
    fig = _line_figure("calibrate-beam: weight against deflection", -d * 1e6, m * G * 1e6,
                       "deflection -d (um)", "weight m g (uN)", k, result.get("stiffness_std"),
                       f"fit k = {plus_minus(k, result.get('stiffness_std'))} N/m")
    return {"stiffness": fig}


def calibrate_displacement_sensor_figures(run: Run, result: dict) -> dict:
    """The sensor's reading against the stage's encoder at each step, and the fitted line
    whose slope corrects the sensor's scale."""
    x, y = _numbers(result.get("encoder")), _numbers(result.get("reading"))
    a = result.get("slope")
    if x is None or y is None or len(x) != len(y) or not isinstance(a, (int, float)):
        return {}
    fig = _line_figure("calibrate-displacement-sensor: reading against encoder", x * 1e6, y * 1e6,
                       "stage encoder (um)", "sensor reading (um)", a, result.get("slope_std"),
                       f"fit slope {plus_minus(a, result.get('slope_std'))}")
    return {"scale": fig}


def calibrate_force_sensor_figures(run: Run, result: dict) -> dict:
    """The sensor's reading under each proof mass against the weight m g, and the fitted line
    (its slope corrects the sensitivity)."""
    m, f = _numbers(result.get("masses")), _numbers(result.get("load_force"))
    s, s0 = result.get("sensitivity"), result.get("sensitivity_driver")
    if m is None or f is None or len(m) != len(f) or not all(isinstance(v, (int, float)) for v in (s, s0)):
        return {}
    from .closed_form import G

    std = result.get("sensitivity_std")
    fig = _line_figure("calibrate-force-sensor: reading against weight", m * G * 1e6, f * 1e6,
                       "weight m g (uN)", "sensor reading (uN)", s / s0,
                       None if not isinstance(std, (int, float)) else std / s0,
                       f"fit sensitivity {plus_minus(s, std)} V/N")
    return {"sensitivity": fig}


def plus_minus(value, std) -> str:
    """``value +- std``: the std to two significant digits and the value to the same decimal
    (JCGM 100:2008, 7.2.6: an uncertainty to at most two significant digits, the value
    rounded to match); far from 1, with a shared power of ten (``(6.08 +- 0.12)e-13``); the
    value alone to 4 significant digits when the std is missing or zero."""
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return "-"
    if not isinstance(std, (int, float)) or not math.isfinite(std) or std <= 0:
        return f"{value:.4g}"
    exp = int(math.floor(math.log10(abs(value)))) if value else int(math.floor(math.log10(std)))
    if -3 <= exp < 5 and std >= 10.0 ** (exp - 8):
        std = float(f"{std:.2g}")           # the rounding may carry a digit (0.096 -> 0.1)
        decimals = max(0, 1 - int(math.floor(math.log10(std))))
        return f"{value:.{decimals}f} +- {std:.{decimals}f}"
    v, e = value / 10.0 ** exp, std / 10.0 ** exp
    return f"({plus_minus(v, e)})e{exp}"


def _std_of(result: dict, key: str, scale: float = 1.0) -> float | None:
    v = result.get(f"{key}_std")
    return float(v) * scale if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _numbers(value) -> np.ndarray | None:
    if isinstance(value, list) and len(value) > 0 and all(
            (isinstance(x, (int, float)) and not isinstance(x, bool)) or x is None for x in value):
        return np.array([np.nan if x is None else x for x in value], float)
    return None


def headline_figure(run: Run, result: dict, signal: str, axis: str, model_curve=None):
    """The protocol's headline relation from its results: measured points with error bars
    from ``<signal>_std`` (and ``<axis>_std``), the model as a curve: ``model_curve(run,
    results) -> (axis values, signal values)`` (SI) when given and it gives one, else the
    results' ``model_<signal>`` at the measured points; None when the results lack the keys."""
    y, x = _numbers(result.get(signal)), _numbers(result.get(axis))
    if y is None or x is None or len(x) != len(y):
        return None
    units = result.get("units") or {}
    ky, uy = scaled(str(units.get(signal, "")))
    kx, ux = scaled(str(units.get(axis, "")))
    ey, ex = _numbers(result.get(f"{signal}_std")), _numbers(result.get(f"{axis}_std"))
    plt = _plt()
    fig, ax = plt.subplots()
    ax.errorbar(x * kx, y * ky, yerr=None if ey is None or len(ey) != len(y) else ey * ky,
                xerr=None if ex is None or len(ex) != len(x) else ex * kx,
                fmt="o", capsize=3, zorder=5, label="measured (+- 1 std)")
    curve = model_curve(run, result) if model_curve is not None else None
    model = _numbers(result.get(f"model_{signal}"))
    if curve is not None:
        ax.plot(np.asarray(curve[0]) * kx, np.asarray(curve[1]) * ky, "k-", lw=1.2, label="model")
        if model is not None and len(model) == len(x):
            ax.plot(x * kx, model * ky, "ks", mfc="none", ms=5, label="model at the measured points")
    elif model is not None and len(model) == len(x):
        order = np.argsort(x)
        ax.plot(x[order] * kx, model[order] * ky, "-", label="model")
    ax.set_xlabel(f"{axis} ({ux})")
    ax.set_ylabel(f"{signal} ({uy})")
    ax.set_title(f"{run.protocol}: {signal} against {axis}", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return fig


def figures_for(run: Run, result: dict | None, headline: tuple[str, str] | None = None,
                own=None, model_curve=None, headline_name: str = "headline") -> dict:
    """Every figure of a run, the headline first: the protocol's ``own`` figures (``(run,
    results) -> {name: Figure}``, the protocol's ``VIEWS.figures``) with ``headline_name`` (its
    ``VIEWS.headline``) moved to the front, or, for a protocol with none, its ``headline``
    relation (signal, axis: results keys) drawn from the results with ``model_curve``; then the
    recorded streams."""
    figs = {}
    if own is not None and result:
        mine = own(run, result)
        if headline_name in mine:
            figs[headline_name] = mine.pop(headline_name)
        figs.update(mine)
    elif result and headline and not any(k.startswith("streams:") for k in headline):
        fig = headline_figure(run, result, *headline, model_curve=model_curve)
        if fig is not None:
            figs["headline"] = fig
    figs["streams"] = streams_figure(run)
    return figs


def tip_model_curve(run: Run, result: dict, points: int = 15):
    """(humidity, pull-off force) of the tip model over the humidity range measured (and a
    little beyond): the Kelvin-radius meniscus at contact plus van der Waals (analysis/nano.py,
    ``model_pull_off``; Lambert 2010, sec. 3.3 and 4.3), for the recorded ``[sample]``; None
    when the sample lacks the tip or the model does not solve."""
    from . import nano

    rh = _numbers(result.get("humidity"))
    sample = run.meta("sample", {}) or {}
    shape = str(sample.get("gripper") or "sphere").lower()
    if rh is None or not len(rh) or shape not in ("sphere", "ellipse"):
        return None
    lo, hi = max(0.02, float(np.nanmin(rh)) - 0.1), min(0.98, float(np.nanmax(rh)) + 0.1)
    grid = np.linspace(lo, hi, points)
    axes = (sample.get("gripper_semi_axis_radial"), sample.get("gripper_semi_axis_axial"))
    try:
        sep = sample.get("contact_separation")
        model = nano.model_pull_off(
            float(sample["gripper_radius"]) if sample.get("gripper_radius") else None, grid,
            float(result.get("temperature") or 293.15), sample.get("liquid", "water"),
            math.radians(float(sample.get("theta_gripper_deg") or 0.0)),
            math.radians(float(sample.get("theta_component_deg") or 0.0)),
            semi_axes=tuple(float(v) for v in axes) if shape == "ellipse" else None,
            separation=None if sep is None else float(sep))
    except (KeyError, TypeError, ValueError, ModelError):
        return None
    return grid, np.asarray(model["pull_off_force"], float)


def calibrate_camera_figures(run: Run, result: dict) -> dict:
    """The camera's scale: the gauge's length in the image (pixels) against its true length,
    the measured point (+- the pixel size's std carried to pixels) and the fitted line
    L_image = L / pixel_size through the origin."""
    ps, gauge = result.get("pixel_size"), result.get("gauge")
    if not all(isinstance(v, (int, float)) and v > 0 for v in (ps, gauge)):
        return {}
    ps_std = result.get("pixel_size_std") if isinstance(result.get("pixel_size_std"), (int, float)) else 0.0
    plt = _plt()
    fig, ax = plt.subplots()
    px = gauge / ps
    ax.errorbar([gauge * 1e3], [px], yerr=[px * ps_std / ps], fmt="o", capsize=3,
                label=f"measured, {int(result.get('frames') or 0)} frame(s) (+- 1 std)")
    ll = np.linspace(0.0, 1.2 * gauge, 50)
    ax.plot(ll * 1e3, ll / ps, "-", lw=1, label=f"fit: pixel size {plus_minus(ps * 1e6, ps_std * 1e6)} um")
    ax.set_xlabel("gauge length (mm)")
    ax.set_ylabel("length in the image (px)")
    ax.set_title("calibrate-camera: image scale", fontsize=9)
    ax.legend(fontsize=7)
    return {"scale": fig}


def _windows(run: Run, start: str, end: str):
    """(event, t0, t1) of each ``start`` event closed by the ``end`` event of its cycle."""
    ends = {e.cycle: e.time for e in run.events if e.kind == end}
    return [(e, e.time, ends[e.cycle]) for e in run.events if e.kind == start and e.cycle in ends]


def _mean_std(stream, t0: float, t1: float) -> tuple[float, float]:
    """Mean of a stream over [t0, t1] and its std of the mean (nan when empty)."""
    m = (stream.time >= t0) & (stream.time <= t1)
    v = stream.value[m]
    if len(v) == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else math.nan


def calibrate_flexure_figures(run: Run, result: dict) -> dict:
    """Per axis, the flexure's deflection under each hung weight (the window's mean +- its std
    of the mean) against the weight, load and unload, and the fitted springs d = F / k + offset
    of each branch (their gap the hysteresis)."""
    from .closed_form import G

    rows = {"z": [], "x": []}
    for e, t0, t1 in _windows(run, "mass", "mass-end"):
        axis, leg = (e.detail.split() + ["", ""])[:2]
        stream = run.streams.get(f"d{axis}")
        if axis in rows and stream is not None:
            rows[axis].append((float(e.value) * G, *_mean_std(stream, t0, t1), leg == "load"))
    present = [a for a in ("z", "x") if len(rows[a]) > 2 and isinstance(result.get(f"stiffness_{a}"), (int, float))]
    if not present:
        return {}
    plt = _plt()
    fig, axs = plt.subplots(1, len(present), figsize=(4.6 * len(present), 4.0), squeeze=False)
    for ax, a in zip(axs[0], present):
        f, d, sd, load = (np.array(c) for c in zip(*rows[a][1:] or rows[a]))
        k = result[f"stiffness_{a}"]
        ff = np.linspace(0.0, float(f.max()), 40)
        for mask, name, mark in ((load.astype(bool), "load", "o"), (~load.astype(bool), "unload", "s")):
            if not mask.any():
                continue
            ax.errorbar(f[mask] * 1e3, d[mask] * 1e6, yerr=np.nan_to_num(sd[mask]) * 1e6, fmt=mark, ms=4,
                        mfc="none" if name == "unload" else None, capsize=2, label=f"{name} (+- 1 std)")
            offset = float(np.mean(d[mask] - f[mask] / k))
            ax.plot(ff * 1e3, (ff / k + offset) * 1e6, "-" if name == "load" else "--", color="k", lw=0.9,
                    label=f"fit {name}" + (f", k = {plus_minus(k, _std_of(result, f'stiffness_{a}'))} N/m"
                                           if name == "load" else ""))
        ax.set_xlabel(f"weight on the {a} axis (mN)")
        ax.set_ylabel(f"deflection d{a} (um)")
        ax.legend(fontsize=7)
    fig.suptitle("calibrate-flexure: deflection against weight", fontsize=9)
    return {"stiffness": fig}


def calibrate_lever_figures(run: Run, result: dict) -> dict:
    """The lever's thermal noise: the Welch power spectrum of the thermal record (+- its std,
    P / sqrt(segments): each bin a chi-squared average) and the fitted harmonic oscillator over
    a white floor whose area gives the thermal stiffness k = kB T / <z^2> (Hutter and Bechhoefer,
    Rev. Sci. Instrum. 64, 1868 (1993); analysis/nano.py, fit_thermal_peak)."""
    from scipy.signal import welch

    from .nano import _sho, fit_thermal_peak

    s = run.streams.get("thermal")
    if s is None or len(s.time) < 8192:
        return {}
    rate = (len(s.time) - 1) / float(s.time[-1] - s.time[0])
    try:
        fit = fit_thermal_peak(s.value, rate)
    except (ModelError, ValueError):
        return {}
    f, p = welch(s.value - s.value.mean(), fs=rate, nperseg=2048)
    m = (f >= 0.05 * rate / 2) & (f <= 0.98 * rate / 2)
    f, p = f[m], p[m]
    plt = _plt()
    fig, ax = plt.subplots()
    ax.errorbar(f / 1e3, p, yerr=p / math.sqrt(fit["segments"]), fmt="o", ms=2, lw=0.5, capsize=0,
                color="0.4", label="measured PSD (+- 1 std)")
    ff = np.linspace(float(f[0]), float(f[-1]), 400)
    k = result.get("cantilever_stiffness")
    ax.plot(ff / 1e3, _sho(ff, fit["white"], _dc_of(fit), fit["resonance"], fit["quality"]), "C1-", lw=1.2,
            label=f"fit: f0 {fit['resonance'] / 1e3:.4g} kHz, Q {fit['quality']:.3g}"
                  + (f"; k = {plus_minus(k, _std_of(result, 'cantilever_stiffness'))} N/m"
                     if isinstance(k, (int, float)) else ""))
    ax.set_yscale("log")
    ax.set_xlabel("frequency (kHz)")
    ax.set_ylabel("power spectral density (V^2/Hz)")
    ax.set_title("calibrate-lever: thermal noise spectrum", fontsize=9)
    ax.legend(fontsize=7)
    return {"thermal": fig}


def _dc_of(fit: dict) -> float:
    # fit_thermal_peak returns the peak's variance <V^2> = dc pi f0 Q / 2: its dc again
    return 2.0 * fit["variance"] / (math.pi * fit["resonance"] * fit["quality"])


def calibrate_shuttle_figures(run: Run, result: dict) -> dict:
    """The shuttle's free ring-down after its release and the fitted damped oscillation, whose
    frequency gives its stiffness k = m (2 pi f)^2 (the resonance method)."""
    rel = [(t0, t1) for _e, t0, t1 in _windows(run, "release", "repeat-end")]
    if "x" not in run.streams or not rel:
        return {}
    s = run.streams["x"]
    m = s.time <= rel[0][1]
    fig = ringdown_figure(s.time[m], s.value[m], rel[0][0], "calibrate-shuttle: ring-down after release",
                          "shuttle x (um)")
    return {} if fig is None else {"ringdown": fig}


def granular_figures(run: Run, result: dict) -> dict:
    """The pile's water content against time (every n-th sample, +- the fit's residual rms) and
    the fitted drying curve (analysis/granular.py: a constant-rate stage, then a falling rate
    towards equilibrium, or the constant-rate line alone when the run did not resolve the
    falling rate), with the critical time; the slope failures marked."""
    from .granular import drying_curve

    s = run.streams.get("water_content")
    ev = result.get("evaporation") or {}
    keys = ("initial_water_content", "rate_water_content", "critical_time", "equilibrium_water_content")
    whole = all(isinstance(ev.get(k), (int, float)) for k in keys)
    if s is None or not len(s.time) or not all(isinstance(ev.get(k), (int, float)) for k in keys[:2]):
        return {}
    plt = _plt()
    fig, ax = plt.subplots()
    hours = 3600.0
    step = max(1, len(s.time) // 60)
    rms = float(ev.get("residual_rms") or 0.0)
    ax.errorbar(s.time[::step] / hours, s.value[::step] * 100, yerr=np.full(len(s.time[::step]), rms * 100),
                fmt="o", ms=2.5, capsize=1.5, color="0.35", label="measured (+- fit rms)")
    tt = np.linspace(float(s.time[0]), float(s.time[-1]), 300)
    # the curve's times count from the wetting, the streams' from the run's start
    wet = run.events_of("wetting")
    t_wet = float(wet[0].time) if wet else 0.0
    if whole:
        ax.plot(tt / hours, drying_curve(tt - t_wet, *(ev[k] for k in keys)) * 100, "C1-", lw=1.2,
                label="fitted drying curve")
        tc = ev["critical_time"] + t_wet
        ax.axvline(tc / hours, color="k", ls="--", lw=0.8,
                   label=f"critical time {plus_minus(tc / hours, _std_of(ev, 'critical_time', 1 / hours))} h")
    else:
        w0, rate = ev["initial_water_content"], ev["rate_water_content"]
        ax.plot(tt / hours, (w0 - rate * (tt - t_wet)) * 100, "C1-", lw=1.2,
                label="fitted constant-rate line (falling rate not resolved)")
    for i, f in enumerate(result.get("failures") or []):
        if isinstance(f, dict) and isinstance(f.get("time"), (int, float)):
            ax.axvline((f["time"] + t_wet) / hours, color="C3", ls=":", lw=0.8,
                       label="slope failure" if i == 0 else None)
    ax.set_xlabel("time since the run's start (h)")
    ax.set_ylabel("water content (%)")
    ax.set_title("granular-evaporation: drying of the pile", fontsize=9)
    ax.legend(fontsize=7)
    return {"drying": fig}


def gripper_feeding_figures(run: Run, result: dict) -> dict:
    """Each dip's hanging drop: its height ratio h/d against its contact angle (+- their stds),
    beside the spherical cap's h/d = tan(theta / 2) / 2, the shape a drop of Bond number much
    below 1 takes on the gripper's disc (gravity flattens it by a fraction of order Bo)."""
    dips = [d for d in result.get("per_dip") or [] if isinstance(d, dict)
            and all(isinstance(d.get(k), (int, float)) for k in ("height_ratio", "contact_angle"))]
    if not dips:
        return {}
    plt = _plt()
    fig, ax = plt.subplots()
    th = np.array([d["contact_angle"] for d in dips])
    hd = np.array([d["height_ratio"] for d in dips])
    ths = np.array([float(d.get("contact_angle_std") or 0.0) for d in dips])
    hds = np.array([float(d.get("height_ratio_std") or 0.0) for d in dips])
    ax.errorbar(th, hd, xerr=ths, yerr=hds, fmt="o", capsize=3, zorder=5, label=f"{len(dips)} dips (+- 1 std)")
    span = max(5.0, 2.0 * float(np.ptp(th)))
    tt = np.linspace(max(1.0, float(th.min()) - span), min(179.0, float(th.max()) + span), 60)
    ax.plot(tt, np.tan(np.radians(tt) / 2) / 2, "k-", lw=1,
            label="spherical cap (Bo -> 0); Bo here "
                  f"{plus_minus(result.get('bond_number', math.nan), _std_of(result, 'bond_number'))}")
    ax.set_xlabel("contact angle on the gripper (deg)")
    ax.set_ylabel("height ratio h/d")
    ax.set_title("gripper-feeding: hanging drop shape", fontsize=9)
    ax.legend(fontsize=7)
    return {"drop_shape": fig}


def stream_figures(run: Run, result: dict) -> dict:
    """Per channel, the samples received against time (every n-th, +- the sample clock's
    jitter, the std of the intervals) and the nominal clock n = rate (t - t0): a gap or a
    drift leaves the line."""
    chans = {k: v for k, v in (result.get("channels") or {}).items()
             if isinstance(v, dict) and k in run.streams and isinstance(v.get("rate"), (int, float))}
    if not chans:
        return {}
    plt = _plt()
    fig, ax = plt.subplots()
    for i, (name, info) in enumerate(chans.items()):
        t = run.streams[name].time
        if len(t) < 3:
            continue
        jitter = float(np.std(np.diff(t), ddof=1))
        step = max(1, len(t) // 40)
        n = np.arange(len(t))
        ax.errorbar(t[::step] - t[0], n[::step], xerr=np.full(len(n[::step]), jitter), fmt="o", ms=3,
                    capsize=2, color=f"C{i}", label=f"{name}: received (+- clock jitter {jitter:.2g} s)")
        tt = np.linspace(0.0, float(t[-1] - t[0]), 50)
        ax.plot(tt, info["rate"] * tt, "-", lw=0.8, color=f"C{i}", alpha=0.7,
                label=f"{name}: nominal {info['rate']:.6g} Hz, {int(info.get('gaps') or 0)} gap(s)")
    integer_axis(ax.yaxis)
    ax.set_xlabel("time since the first sample (s)")
    ax.set_ylabel("samples received")
    ax.set_title("stream: samples against the nominal clock", fontsize=9)
    ax.legend(fontsize=7)
    return {"clock": fig}


def hysteresis_figures(run: Run, result: dict) -> dict:
    """The advancing and receding contact angles on the gripper, each side's (+- its std) and
    their combination, and the hysteresis between them (Lambert 2010, sec. 6.2.4, fig. 6.10:
    the gripper moved down to advance the line, up to recede it). No model curve: "there is no
    model giving the contact angles" (Lambert 2010, sec. 6.2.3); they are measured to be fed
    to the force models."""
    keys = [(p, side) for p in ("advancing", "receding") for side in ("left", "right", "")]
    have = [(p, side) for p, side in keys if isinstance(result.get(f"{p}_angle{'_' + side if side else ''}"),
                                                        (int, float))]
    if not have:
        return {}
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.8, 4.0))
    for j, side in enumerate(("left", "right", "")):
        xs, ys, es = [], [], []
        for i, p in enumerate(("advancing", "receding")):
            key = f"{p}_angle{'_' + side if side else ''}"
            if (p, side) in have:
                xs.append(i + (j - 1) * 0.12)
                ys.append(result[key])
                es.append(_std_of(result, key) or 0.0)
        ax.errorbar(xs, ys, yerr=es, fmt="os^"[j], capsize=3, label=side or "both sides combined")
    ax.set_xticks([0, 1], ["advancing", "receding"])
    if isinstance(result.get("hysteresis"), (int, float)):
        ax.set_title(f"contact-angle hysteresis {plus_minus(result['hysteresis'], _std_of(result, 'hysteresis'))} deg",
                     fontsize=9)
    ax.set_ylabel("contact angle (deg)")
    ax.legend(fontsize=7)
    return {"angles": fig}
