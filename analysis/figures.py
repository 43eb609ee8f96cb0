"""Figures of a run, one style for all: matplotlib (Agg), SI units with prefixes in every axis
label. Each function takes a Run (and its results) and returns a matplotlib Figure."""
from __future__ import annotations

import math

import numpy as np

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
            d = (result.get("rupture_distance") or [math.nan])[i]
            if d is not None and math.isfinite(d):
                ax.axvline(d * 1e6, ls=":", lw=0.8, color=ax.lines[-1].get_color())
        model = result.get("model_pull_off_force")
        if model is not None and math.isfinite(model):
            ax.axhline(-model * 1e6, color="k", ls="--", lw=0.8, label="model pull-off force")
        ax.set_xlabel("separation (um)")
        ax.set_ylabel("force on the gripper (uN)")
        ax.legend()
        ax.set_title("pull-off: force against separation (retracts)")
        figs["force_distance"] = fig
    forces = [x for x in result.get("pull_off_force") or [] if x is not None]
    model = result.get("model_pull_off_force")
    if forces:
        fig, ax = plt.subplots(figsize=(4.2, 4.0))
        ax.plot(range(1, len(forces) + 1), np.array(forces) * 1e6, "o", label="measured")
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
    a1.errorbar(f, result["gain"], yerr=result.get("gain_std"), fmt="o", ms=4, label="measured")
    a2.plot(f, result["phase"], "o", ms=4)
    ff = np.logspace(math.log10(f.min()), math.log10(f.max()), 200)
    for key, label, style in (("", "fit", "-"), ("model_", "model", "--")):
        k, b, m = (result.get(f"{key}{q}") for q in ("stiffness", "damping", "mass"))
        if None in (k, b, m):
            continue
        w = 2 * math.pi * ff
        g = k + 1j * w * b - m * w * w
        a1.plot(ff, np.abs(g), style, lw=1, label=label)
        a2.plot(ff, np.degrees(np.angle(g)), style, lw=1)
    a1.set_xscale("log")
    a1.set_yscale("log")
    a1.set_ylabel("|H| (N/m)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.legend()
    return {"bode": fig}


def lateral_static_figures(run: Run, result: dict) -> dict:
    plt = _plt()
    shift, force = result.get("shift"), result.get("force")
    if not shift:
        return {}
    fig, ax = plt.subplots()
    sh, fo = np.asarray(shift), np.asarray(force)
    ax.plot(sh * 1e6, fo * 1e6, "o", label="measured")
    k = result.get("lateral_stiffness")
    if k is not None:
        ax.plot(sh * 1e6, -k * sh * 1e6 + (fo + k * sh).mean() * 1e6, "-", label=f"fit k = {k:.4g} N/m")
    km = result.get("model_lateral_stiffness")
    if km is not None:
        ax.plot(sh * 1e6, -km * sh * 1e6, "--", label=f"model pi R gamma / h = {km:.4g} N/m")
    ax.set_xlabel("shift e - x (um)")
    ax.set_ylabel("lateral force (uN)")
    ax.legend()
    return {"force_shift": fig}


def lateral_dynamic_figures(run: Run, result: dict) -> dict:
    plt = _plt()
    if "x" not in run.streams:
        return {}
    s = run.streams["x"]
    fig, ax = plt.subplots()
    ax.plot(s.time, s.value * 1e6, lw=0.6, label="x(t)")
    tau = result.get("tau_c")
    rel = [e.time for e in run.events if e.kind == "release"]
    if tau and rel:
        t0 = rel[0]
        m = s.time >= t0
        if m.any():
            a0 = np.max(np.abs(s.value[m] - s.value[m][-1]))
            tt = s.time[m]
            env = a0 * np.exp(-(tt - t0) / tau)
            ax.plot(tt, (s.value[m][-1] + env) * 1e6, "k--", lw=0.8, label=f"envelope tau_c = {tau:.4g} s")
            ax.plot(tt, (s.value[m][-1] - env) * 1e6, "k--", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("shuttle x (um)")
    ax.legend()
    return {"decay": fig}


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
        ax.plot(ul * 1e6, fl * 1e3, "o", ms=3, label="load")
        ax.plot(uu * 1e6, fu * 1e3, "s", ms=3, mfc="none", label="unload")
        top = float(max(ul.max(initial=0.0), uu.max(initial=0.0)))
        u = np.linspace(0.0, top, 2)
        k = c["fit_stiffness"]
        ax.plot(u * 1e6, (c["fit_load"] + k * u) * 1e3, "k-", lw=0.8,
                label=f"threshold {result[f'threshold_force_{name}'] * 1e3:.0f} mN, k {k / 1e3:.3g} kN/m")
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
    ax.errorbar(x, y, yerr=yerr, fmt="o", capsize=3, label="measured")
    xx = np.linspace(min(0.0, float(np.min(x))), float(np.max(x)), 50)
    b = float(np.mean(y) - slope * np.mean(x))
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
    """``value +- std``: the std to two significant digits, the value to the same decimal;
    the value to 4 significant digits when the std is below its last one or missing."""
    if not isinstance(std, (int, float)) or not math.isfinite(std) or std <= 0:
        return f"{value:.4g}"
    decimals = 1 - int(math.floor(math.log10(std)))
    if value and decimals > 4 - int(math.floor(math.log10(abs(value)))) + 3:
        return f"{value:.4g} +- {std:.2g}"
    return f"{value:.{max(decimals, 0)}f} +- {std:.{max(decimals, 0)}f}"


def _numbers(value) -> np.ndarray | None:
    if isinstance(value, list) and len(value) > 0 and all(
            (isinstance(x, (int, float)) and not isinstance(x, bool)) or x is None for x in value):
        return np.array([np.nan if x is None else x for x in value], float)
    return None


def headline_figure(run: Run, result: dict, signal: str, axis: str):
    """The protocol's headline relation from its results: measured points with error bars
    from ``<signal>_std`` (and ``<axis>_std``), the model ``model_<signal>`` drawn as a curve
    when the results hold it; None when the results lack the keys."""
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
                fmt="o", capsize=3, label="measured (+- 1 std)")
    model = _numbers(result.get(f"model_{signal}"))
    if model is not None and len(model) == len(x):
        order = np.argsort(x)
        ax.plot(x[order] * kx, model[order] * ky, "-", label="model")
    elif isinstance(result.get(f"model_{signal}"), (int, float)):
        ax.axhline(float(result[f"model_{signal}"]) * ky, ls="--", label="model")
    ax.set_xlabel(f"{axis} ({ux})")
    ax.set_ylabel(f"{signal} ({uy})")
    ax.set_title(f"{run.protocol}: {signal} against {axis}", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return fig


def figures_for(run: Run, result: dict | None, headline: tuple[str, str] | None = None,
                own=None) -> dict:
    """Every figure of a run: its streams, then its protocol's ``own`` figures (``(run,
    results) -> {name: Figure}``, the protocol's ``VIEWS.figures``); a protocol with none gets
    its ``headline`` relation (signal, axis: results keys) drawn from the results."""
    figs = {"streams": streams_figure(run)}
    if own is not None and result:
        figs.update(own(run, result))
    elif result and headline and not any(k.startswith("streams:") for k in headline):
        fig = headline_figure(run, result, *headline)
        if fig is not None:
            figs["headline"] = fig
    return figs
