"""Analysis of a harmonic-response run (Lambert 2010, sec. 5.2.2, 4.3.4, appendix E): per frequency the
amplitude and phase of displacement and force by linear least-squares sine fits with
uncertainties, the complex transfer function H = F / x, then k, b, m by weighted least
squares on Re H = k - w^2 m and Im H = w b, the regime per frequency, and the Kelvin-Voigt
model's k, b, m (4.44-4.46) for the recorded geometry and liquid."""
from __future__ import annotations

import copy
import functools
import math

import numpy as np

from . import axial_dynamics
from .budget import combine, component, monte_carlo, sample_input, versus_model
from .liquids import liquid as find_liquid
from .runfile import Run


def fit_sine(t, y, frequency: float) -> dict:
    """y = a sin(wt) + b cos(wt) + c: the complex amplitude A (y ~ Re(A e^{iwt}) + c)
    and its standard deviation from the residuals."""
    w = 2 * math.pi * frequency
    X = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ coef
    dof = max(len(y) - 3, 1)
    sigma2 = float(resid @ resid) / dof
    cov = sigma2 * np.linalg.inv(X.T @ X)
    a, b = coef[0], coef[1]
    amp = complex(b, -a)            # a sin + b cos = Re((b - i a) e^{iwt})
    std = math.sqrt(max(cov[0, 0], cov[1, 1]))
    return {"amplitude": amp, "std": std, "offset": float(coef[2]), "rms_residual": math.sqrt(sigma2)}


def fit_kbm(freqs, H, H_std) -> dict:
    """Weighted least squares for (k, b, m) on the real and imaginary parts of H."""
    w = 2 * np.pi * np.asarray(freqs)
    H = np.asarray(H)
    s = np.maximum(np.asarray(H_std), 1e-300)
    rows = np.vstack([np.column_stack([np.ones_like(w), np.zeros_like(w), -w * w]) / s[:, None],
                      np.column_stack([np.zeros_like(w), w, np.zeros_like(w)]) / s[:, None]])
    rhs = np.concatenate([H.real / s, H.imag / s])
    p, *_ = np.linalg.lstsq(rows, rhs, rcond=None)
    resid = rhs - rows @ p
    chi2 = float(resid @ resid) / max(len(rhs) - 3, 1)
    cov = np.linalg.inv(rows.T @ rows) * max(chi2, 1.0)
    std = np.sqrt(np.diag(cov))
    return {"stiffness": float(p[0]), "damping": float(p[1]), "mass": float(p[2]),
            "stiffness_std": float(std[0]), "damping_std": float(std[1]), "mass_std": float(std[2]),
            "reduced_chi2": chi2}


def sensor_response(frequency: float, resonance: float, damping_ratio: float) -> complex:
    """A second-order force sensor's response 1 / (1 - r^2 + 2 i zeta r), r = f / f_res."""
    r = frequency / resonance
    return 1.0 / complex(1.0 - r * r, 2.0 * damping_ratio * r)


def measure_frames(run: Run) -> dict:
    """Gap, volume and contact angles from the run's camera frames (the first is the dry
    reference), with their spread over the frames; empty when the run holds no frames."""
    from .image.measure import measure
    from .runfile import NoFrames, read_frames

    try:
        frames, _, attrs = read_frames(run.path, "camera")
    except NoFrames:
        return {}
    if len(frames) < 2:
        return {}
    ids = run.meta("instruments", {}) or {}
    size = (ids.get("camera", {}) or {}).get("pixel_size")
    rows = [measure(f, frames[0], pixel_size=size) for f in frames[1:]]
    good = [r for r in rows if r.get("valid")]
    out = {"image_frames": len(rows), "image_valid_frames": len(good)}
    if not good:
        out["image_flags"] = sorted({f for r in rows for f in r.get("flags", [])})
        return out
    keys = ["gap", "volume"] + [f"contact_angle_{a}_{b}" for a in ("top", "bottom") for b in ("left", "right")]
    for k in keys:
        vals = np.array([r[k] for r in good])
        out[f"image_{k}"] = float(vals.mean())
        # the spread over the frames, never below a frame's own std (frames measured against one
        # dry reference share its face lines: their gaps agree to 1e-15 m, not to the lines' std)
        own = float(np.median([r.get(k + "_std", 0.0) for r in good]))
        out[f"image_{k}_std"] = max(float(vals.std(ddof=1)) if len(vals) > 1 else 0.0, own)
    # the gap scales as the pixel size, the volume as its cube: the scale's relative std enters
    # each as a type B component (analysis/budget.py)
    from .budget import combine, component, pixel_size_scale, relative

    rel, rel_source = pixel_size_scale(run)
    for k, power in (("gap", 1.0), ("volume", 3.0)):
        v = out[f"image_{k}"]
        comps = [component("frames (spread over the frames, not below a frame's own fit)", "A", v,
                           out[f"image_{k}_std"], 1.0, "scatter")]
        if size:
            comps.append(relative("pixel size", "B", rel, v, rel_source, value=float(size), power=power))
        out[f"image_{k}_std"], out[f"image_{k}_budget"] = combine(comps)
    for k in keys[2:]:                  # an angle does not scale with the pixel size
        out[f"image_{k}_std"], out[f"image_{k}_budget"] = combine([component(
            "frames (spread over the frames, not below a frame's own fit)", "A", out[f"image_{k}"],
            out[f"image_{k}_std"], 1.0, "scatter")])
    out["image_units"] = good[0]["units"]
    return out


def force_sensor_dynamics(run: Run, calibration_file: str | None = None) -> dict:
    """The force sensor's resonance and damping ratio the analysis divides out, and where they
    come from: a calibrate-force-sensor file given here (its ``[force_sensor]`` table), else the
    run's instrument identity (a calibration file the driver loaded, the certificate, or the
    driver's nominal constants)."""
    sensor = (run.meta("instruments", {}) or {}).get("force", {}) or {}
    if calibration_file:
        import tomllib

        with open(calibration_file, "rb") as fh:
            table = tomllib.load(fh).get("force_sensor", {})
        if "resonance" not in table or "damping_ratio" not in table:
            raise ValueError(f"calibration file {calibration_file}: no [force_sensor] resonance and damping_ratio")
        out = {"resonance": float(table["resonance"]), "damping_ratio": float(table["damping_ratio"]),
               "resonance_std": float(table.get("resonance_std", 0.0)),
               "damping_ratio_std": float(table.get("damping_ratio_std", 0.0)), "source": str(calibration_file)}
        if "sensitivity" in table:       # static loads (issue 13): the force's gain against the run's
            out["sensitivity"] = float(table["sensitivity"])
            out["sensitivity_std"] = float(table.get("sensitivity_std", 0.0))
        return out
    source = str(sensor.get("calibration") or "")
    if source.startswith("calibration file "):
        source = source[len("calibration file "):]
    elif not source:
        source = "nominal" if {"resonance", "damping_ratio"} & set(sensor.get("assumed", [])) else "certificate"
    return {"resonance": sensor.get("resonance"), "damping_ratio": float(sensor.get("damping_ratio", 0.0) or 0.0),
            "resonance_std": float(sensor.get("resonance_std", 0.0) or 0.0),
            "damping_ratio_std": float(sensor.get("damping_ratio_std", 0.0) or 0.0), "source": source}


def _sensor_stds(run: Run, dyn: dict) -> dict:
    """(std, source) of the force sensor's sensitivity, resonance and damping ratio: the analysis'
    calibration file's, else the run's driver's (its bench file, calibration file or the
    driver's assumed tolerances, identity()["std_sources"])."""
    sensor = (run.meta("instruments", {}) or {}).get("force", {}) or {}
    sources = sensor.get("std_sources") or {}
    out = {}
    for key in ("sensitivity", "resonance", "damping_ratio"):
        if key in dyn and f"{key}_std" in dyn and dyn["source"] not in ("nominal", "certificate"):
            out[key] = (float(dyn[f"{key}_std"]), f"calibration file {dyn['source']}")
            continue
        std = sensor.get(f"{key}_std")
        out[key] = (float(std or 0.0), str(sources.get(key) or ("driver (no std recorded)" if std is None
                                                                 else "bench file")))
    return out


def _kbm_budgets(result: dict, freqs, raw, H_std, dyn: dict, stds: dict) -> None:
    """The budgets of k, b and m (GUM, JCGM 100:2008 5.1.2): the fit's (type A) and the force
    sensor's figures (type B): its sensitivity as a relative gain (each of k, b, m is
    proportional to 1 / sensitivity), its resonance and damping ratio by re-fitting with each
    moved by its std (finite-difference sensitivity coefficients). Sets ``<k>_std`` and
    ``<k>_budget``."""
    from .budget import combine, component, relative

    keys = ("stiffness", "damping", "mass")
    comps = {k: [component("fit (weighted least squares on H = F/x, reduced chi2 >= 1)", "A", result[k],
                           result[f"{k}_std"], 1.0, "scatter")] for k in keys}
    s_std, s_source = stds["sensitivity"]
    s_value = float(dyn.get("sensitivity") or result.get("force_sensor_sensitivity") or 0.0)
    if s_value > 0:
        for k in keys:
            comps[k].append(relative("force sensor sensitivity", "B", s_std / s_value, result[k], s_source,
                                     value=s_value, power=-1.0))
    resonance, zeta = dyn["resonance"], dyn["damping_ratio"]
    if resonance:
        for name in ("resonance", "damping_ratio"):
            d, source = stds[name]
            if not d > 0:
                continue
            res_, z_ = (float(resonance) + d, zeta) if name == "resonance" else (float(resonance), zeta + d)
            moved = fit_kbm(freqs, [h / sensor_response(f, res_, z_) for f, h in zip(freqs, raw)], H_std)
            value = float(resonance) if name == "resonance" else zeta
            for k in keys:
                comps[k].append(component(f"force sensor {name.replace('_', ' ')}", "B", value, d,
                                          (moved[k] - result[k]) / d, source))
    for k in keys:
        result[f"{k}_std"], result[f"{k}_budget"] = combine(comps[k])


def _kv_model(part: str, pad_radius, gap, volume, surface_tension, viscosity, density) -> float:
    return _kv(pad_radius, gap, volume, surface_tension, viscosity, density)[part]


@functools.lru_cache(maxsize=1024)
def _kv(*args) -> dict:
    # the three parts' Monte Carlo runs draw the same inputs (one seed): one model call a draw
    return axial_dynamics.kelvin_voigt(*args)


@functools.lru_cache(maxsize=64)
def _kv_budget(part: str, inputs: tuple):
    return monte_carlo(list(inputs), functools.partial(_kv_model, part), draws=200, seed=1)


def model_budgets(sample: dict, r: float, gap: float, volume: float, gamma: float, viscosity: float,
                  density: float) -> dict:
    """Stds and budgets of the meniscus's Kelvin-Voigt model k, b, m (analysis.axial_dynamics.
    kelvin_voigt; its squeeze-film added mass Lambert 2010 eq. 4.46) from the sample's tolerances ([sample]
    <key>_std, else
    analysis.budget.SAMPLE_TOLERANCES), Monte Carlo (JCGM 101:2008, memoised per sample)."""
    inputs = (sample_input(sample, "pad_radius", "pad radius", r, "radius"),
              sample_input(sample, "gap", "gap", gap, "gap"),
              sample_input(sample, "volume", "liquid volume", volume, "volume"),
              sample_input(sample, "surface_tension", "surface tension", gamma, "surface_tension"),
              sample_input(sample, "viscosity", "viscosity", viscosity, "viscosity"),
              sample_input(sample, "density", "density", density, "density"))
    out = {}
    for part in ("stiffness", "damping", "mass"):
        _value, std, budget = _kv_budget(part, inputs)
        out[f"model_{part}_std"], out[f"model_{part}_budget"] = std, copy.deepcopy(budget)
    return out


def analyze_run(run: Run, force_sensor_calibration: str | None = None) -> dict:
    """``force_sensor_calibration``: a calibrate-force-sensor file whose identified response is
    divided out instead of the one the run's force sensor declared."""
    s = run.streams
    dyn = force_sensor_dynamics(run, force_sensor_calibration)
    resonance, zeta = dyn["resonance"], dyn["damping_ratio"]
    # a calibrated sensitivity rescales the recorded force: F_true = F_run s_run / s_cal
    s_run = float(((run.meta("instruments", {}) or {}).get("force", {}) or {}).get("sensitivity") or 0.0)
    gain = s_run / dyn["sensitivity"] if "sensitivity" in dyn and s_run > 0 else 1.0
    for name in ("displacement", "force"):
        if name not in s or len(s[name].time) == 0:
            raise ValueError(f"{run.path}: stream {name!r} is missing or empty")
    segments = [e for e in run.events if e.kind == "frequency"]
    ends = {e.cycle: e.time for e in run.events if e.kind == "frequency-end"}
    freqs, H, H_std, gains, phases, raw = [], [], [], [], [], []
    tx, x = s["displacement"].time, s["displacement"].value
    tf, f = s["force"].time, s["force"].value
    for e in segments:
        freq = float(e.detail.split()[0])
        t0, t1 = e.time, ends.get(e.cycle, tx[-1])
        mx = (tx >= t0) & (tx <= t1)
        mf = (tf >= t0) & (tf <= t1)
        if mx.sum() < 10 or mf.sum() < 10:
            continue
        fx = fit_sine(tx[mx] - t0, x[mx], freq)
        ff = fit_sine(tf[mf] - t0, f[mf], freq)
        h = gain * ff["amplitude"] / fx["amplitude"]
        raw.append(h)
        if resonance:              # undo the force sensor's own dynamics
            h = h / sensor_response(freq, float(resonance), zeta)
        rel = math.hypot(ff["std"] / abs(ff["amplitude"]), fx["std"] / abs(fx["amplitude"]))
        freqs.append(freq)
        H.append(h)
        H_std.append(abs(h) * rel)
        gains.append(abs(h))
        phases.append(math.degrees(math.atan2(h.imag, h.real)))
    if len(freqs) < 3:
        raise ValueError(f"{run.path}: fewer than three frequencies to fit k, b and m")
    result = fit_kbm(freqs, H, H_std)
    result["force_sensor_sensitivity"] = float(dyn.get("sensitivity") or s_run)
    _kbm_budgets(result, freqs, raw, H_std, dyn, _sensor_stds(run, dyn))
    result.update({"frequencies": freqs, "gain": gains, "phase": phases, "gain_std": H_std,
                   "regimes": [axial_dynamics.regime(fr, result["stiffness"], result["damping"],
                                                     result["mass"]) for fr in freqs]})
    sample = run.meta("sample", {}) or {}
    if sample:
        liq = find_liquid(sample["liquid"])
        r, gap = float(sample["pad_radius"]), float(sample["gap"])
        vol = float(sample.get("volume") or math.pi * r * r * gap)
        kv = axial_dynamics.kelvin_voigt(r, gap, vol, liq.surface_tension, liq.viscosity, liq.density)
        result.update({"model_stiffness": kv["stiffness"], "model_damping": kv["damping"],
                       "model_mass": kv["mass"]})
        result.update(model_budgets(sample, r, gap, vol, float(sample.get("surface_tension", liq.surface_tension)),
                                    liq.viscosity, liq.density))
        for k in ("stiffness", "damping", "mass"):
            result.update(versus_model(result, k, f"{k}_std", f"model_{k}"))
    result.update(measure_frames(run))
    result["status"] = run.status
    result["sensor_correction"] = (f"divided by the force sensor's response (resonance {resonance:g} Hz, "
                                   f"damping ratio {zeta:g}; {dyn['source']})" if resonance else "none")
    result["force_sensor_calibration"] = dyn["source"] if resonance else "none"
    result["force_sensor_gain"] = gain
    if resonance:
        stds = _sensor_stds(run, dyn)
        result.update({"force_sensor_resonance": float(resonance), "force_sensor_damping_ratio": zeta})
        for key, value in (("resonance", float(resonance)), ("damping_ratio", zeta)):
            # the figure the run divided out: a calibration file's or the driver's, with its std
            result[f"force_sensor_{key}_std"], result[f"force_sensor_{key}_budget"] = combine([component(
                f"force sensor {key.replace('_', ' ')}", "B", value, dyn[f"{key}_std"], 1.0, stds[key][1])])
    result["units"] = {"stiffness": "N/m", "damping": "N s/m", "mass": "kg", "frequencies": "Hz",
                       "gain": "N/m", "gain_std": "N/m", "phase": "deg", "model_stiffness": "N/m",
                       "model_damping": "N s/m", "model_mass": "kg",
                       "force_sensor_resonance": "Hz", "force_sensor_resonance_std": "Hz"}
    for k in ("stiffness", "damping", "mass"):
        result["units"][k + "_std"] = result["units"][k]
    result["units"].update({"reduced_chi2": "1", "force_sensor_gain": "1", "force_sensor_sensitivity": "V/N",
                            "force_sensor_damping_ratio": "1", "force_sensor_damping_ratio_std": "1",
                            "image_frames": "1", "image_valid_frames": "1"})
    image_units = result.get("image_units") if isinstance(result.get("image_units"), dict) else {}
    for key in list(result):                    # image_gap, image_volume, the four contact angles
        if key.startswith("image_") and image_units.get(key[len("image_"):]):
            result["units"][key] = image_units[key[len("image_"):]]
    return result
