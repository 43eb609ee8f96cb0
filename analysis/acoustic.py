"""The acoustic wire technique (Lambert 2010, sec. 5.5, eqs. 5.1-5.2, figure 5.21).

- The wire's restoring force on the sphere is F_wire = -P delta / L_wire with
  P = P_wire / 2 + P_sphere (eq. 5.2), P_wire = pi R_w^2 L_w (rho_w - rho_s) g and
  P_sphere = (4/3) pi a^3 (rho_o - rho_s) g; the wire-weight correction P_wire / (2 P_sphere)
  is reported (the seed finds 1.4 %). delta = z_sphere - z_base (the sign that makes eq. 5.1 a
  restoring force); at equilibrium F_ac(z_sphere) = -F_wire (sec. 5.5.1).
- The model: Gor'kov's potential (L. P. Gor'kov, Sov. Phys. Dokl. 6 (1962) 773; in the form
  U = V [f1 <p^2> / (2 rho c^2) - (3/4) f2 rho <v^2>] of H. Bruus, Lab Chip 12 (2012) 1014,
  "Acoustofluidics 7", eqs. 8-10) on the axis of the levitator's third mode
  p = P0 cos(k_z (L_r - z)), k_z = n pi / L_r, whose axial velocity carries (k_z / k)^2:
  F_z = -V P0^2 k_z / (rho c^2) [f1 / 4 + (3/8) f2 (k_z / k)^2] sin(2 k_z (L_r - z)),
  times the finite-size factor C(ka) = Y_st(ka) / ((10/3) ka), Y_st being the exact
  plane-standing-wave force function of a rigid sphere (L. V. King, Proc. R. Soc. A 147 (1934)
  212; in T. Hasegawa and K. Yosioka, J. Acoust. Soc. Am. 46 (1969) 1139, form
  Y_st = -(4 / x^2) sum (-1)^n (n+1) [beta_n (1 + 2 alpha_{n+1}) - beta_{n+1} (1 + 2 alpha_n)],
  s_n = alpha_n + i beta_n = -j_n'(x) / h_n'(x)); C -> 1 for ka -> 0, about 0.75 at the seed's
  ka = 0.72. The force evolves as |F| sin(2 k z0) (sec. 5.5.2).
- The image side: ``track_sphere`` finds the source face and the sphere's centroid in a
  back-lit side view.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import curve_fit
from scipy.special import spherical_jn, spherical_yn

G = 9.81


# --- wire ----------------------------------------------------------------------------------

def sphere_weight(radius, density, fluid_density=1.204):
    return 4.0 / 3.0 * math.pi * radius ** 3 * (density - fluid_density) * G


def wire_weight(diameter, length, density, fluid_density=1.204):
    return math.pi * (diameter / 2) ** 2 * length * (density - fluid_density) * G


def wire_stiffness(p_sphere, p_wire, length) -> float:
    """k_wire = P / L_wire with P = P_wire / 2 + P_sphere (Lambert 2010, eq. 5.2)."""
    if not length > 0:
        raise ValueError(f"wire length must be positive, got {length}")
    return (p_wire / 2 + p_sphere) / length


def wire_force(delta, stiffness):
    """F_wire = -k_wire delta (eqs. 5.1-5.2), delta = z_sphere - z_base."""
    return -stiffness * np.asarray(delta, float)


# --- model ---------------------------------------------------------------------------------

def contrast_factors(rho, c, rho_p, c_p):
    """Gor'kov's monopole and dipole factors f1 = 1 - kappa_p / kappa_0, f2 = 2 (rho_p - rho) /
    (2 rho_p + rho) (Bruus 2012, eq. 10)."""
    f1 = 1.0 - (rho * c * c) / (rho_p * c_p * c_p)
    f2 = 2.0 * (rho_p - rho) / (2.0 * rho_p + rho)
    return f1, f2


def king_standing_wave_function(x: float, terms: int | None = None) -> float:
    """Y_st(ka) of a rigid sphere in a plane standing wave (King 1934; Hasegawa & Yosioka 1969):
    F = pi a^2 E Y_st sin(2 k h)."""
    if not x > 0:
        raise ValueError(f"ka must be positive, got {x}")
    n_max = terms or int(x + 15)
    # every order in one call of each Bessel function (per call, scipy's wrapper costs more
    # than the function; the model budget's Monte Carlo asks for this a hundred times)
    orders = np.arange(n_max + 2)
    jd, yd = spherical_jn(orders, x, True), spherical_yn(orders, x, True)
    s = (-jd / (jd + 1j * yd)).tolist()
    total = 0.0
    for n in range(n_max + 1):
        a0, b0, a1, b1 = s[n].real, s[n].imag, s[n + 1].real, s[n + 1].imag
        total += (-1) ** n * (n + 1) * (b0 * (1 + 2 * a1) - b1 * (1 + 2 * a0))
    return -4.0 / (x * x) * total


def finite_size_factor(ka: float) -> float:
    """C(ka) = Y_st(ka) / Y_st's small-ka limit (10/3) ka."""
    return king_standing_wave_function(ka) / (10.0 / 3.0 * ka)


def axial_force(z, pressure, frequency, reflector_distance, mode, radius, rho=1.204, c=343.2,
                rho_p=7870.0, c_p=5055.3, finite_size=True):
    """Model F_z(z) on the levitator axis (N, +z towards the reflector); ``pressure`` is the
    antinode amplitude P0 (Pa)."""
    z = np.asarray(z, float)
    k = 2 * math.pi * frequency / c
    kz = mode * math.pi / reflector_distance
    f1, f2 = contrast_factors(rho, c, rho_p, c_p)
    vol = 4.0 / 3.0 * math.pi * radius ** 3
    amp = vol * pressure ** 2 * kz / (rho * c * c) * (f1 / 4 + 3.0 / 8.0 * f2 * (kz / k) ** 2)
    if finite_size:
        amp *= finite_size_factor(k * radius)
    return -amp * np.sin(2 * kz * (reflector_distance - z))


def node_positions(reflector_distance, mode):
    """Pressure nodes of p = P0 cos(k_z (L_r - z)): the stable positions of a dense sphere."""
    kz = mode * math.pi / reflector_distance
    return [reflector_distance - (m + 0.5) * math.pi / kz for m in range(mode)][::-1]


def fit_sinusoid(z, f, kz0, z0):
    """F = A sin(2 kappa (z_s - z)): amplitude, wavenumber and a stable zero (A > 0)."""
    z, f = np.asarray(z, float), np.asarray(f, float)

    def law(zz, A, kappa, zs):
        return A * np.sin(2 * kappa * (zs - zz))

    p, cov = curve_fit(law, z, f, p0=[max(np.max(np.abs(f)), 1e-12), kz0, z0], maxfev=20000)
    A, kappa, zs = p
    if A < 0:                        # the same law with A > 0: zs' = zs + pi / (2 kappa)
        A, zs = -A, zs + math.pi / (2 * kappa)
        jac = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -math.pi / (2 * kappa * kappa), 1.0]])
        cov = jac @ cov @ jac.T
    err = np.sqrt(np.diag(cov))
    return {"amplitude": float(A), "wavenumber": float(kappa), "stable": float(zs),
            "amplitude_std": float(err[0]), "wavenumber_std": float(err[1]), "stable_std": float(err[2]),
            "covariance": cov.tolist(),
            "rms": float(np.sqrt(np.mean((f - law(z, A, kappa, zs)) ** 2)))}


def stable_position_std(fit: dict, positions, z_plumb: float, stiffness: float, sigma_z: float,
                        u_pix: float) -> list[float]:
    """One standard uncertainty per stable position x_j = z_s + m_j pi / kappa of ``fit``:

    - the fit: var(z_s) + m^2 var(P) + 2 m cov(z_s, P), P = pi / kappa, dP/dkappa = -pi / kappa^2
      (curve_fit's covariance; the positions away from the fitted zero carry the period's error);
    - the tracker and the plumb offset: ``sigma_z``;
    - the camera scale (relative ``u_pix``, one error for the whole run): a scale error eps moves
      a camera position by -eps z from the source face, and makes delta wrong by -eps (z - z_plumb)
      (the base offset was taken at the plumb reading), a force k delta that moves the zero of
      F_ac, whose slope there is -2 kappa A, by -eps (k / (2 kappa A)) (z - z_plumb); together
      u_pix |z + k (z - z_plumb) / (2 kappa A)|.
    The camera-scale part is common to all the positions (fully correlated)."""
    cov = np.asarray(fit["covariance"], float)
    kappa, A, zs = fit["wavenumber"], fit["amplitude"], fit["stable"]
    period = math.pi / kappa
    slope = 2 * kappa * A
    out = []
    for x in positions:
        m = round((x - zs) / period)
        g = np.array([0.0, -m * math.pi / kappa ** 2, 1.0])      # d x / d (A, kappa, z_s)
        var_fit = float(g @ cov @ g)
        scale = u_pix * (x + stiffness * (x - z_plumb) / slope)
        out.append(math.sqrt(max(var_fit, 0.0) + sigma_z ** 2 + scale ** 2))
    return out


def stable_position_budgets(fit, positions, z_plumb, stiffness, sigma_z, u_pix) -> list[list[dict]]:
    """Each stable position's budget, the terms of ``stable_position_std``: the sinusoid fit
    (its covariance, type A), one position's tracking uncertainty (type B, the setting
    position_uncertainty) and the camera's scale (type B, relative u_pix)."""
    from .budget import combine, component

    cov = np.asarray(fit["covariance"], float)
    kappa, A, zs = fit["wavenumber"], fit["amplitude"], fit["stable"]
    period, slope = math.pi / kappa, 2 * kappa * A
    out = []
    for x in positions:
        m = round((x - zs) / period)
        g = np.array([0.0, -m * math.pi / kappa ** 2, 1.0])
        out.append(combine([
            component("sinusoid fit (stable point and wavenumber, covariance)", "A", x,
                      math.sqrt(max(float(g @ cov @ g), 0.0)), 1.0, "scatter"),
            component("sphere position tracking", "B", x, sigma_z, 1.0, "settings position_uncertainty"),
            component("camera scale (relative)", "B", 1.0, u_pix, x + stiffness * (x - z_plumb) / slope,
                      "settings pixel_size_uncertainty")])[1])
    return out


#: the levitator's sample inputs when the [sample] table gives no <key>_std (assumed): the
#: sphere's radius to 1 % (a bearing ball's grade is far finer; a glued one is not), the air's
#: density and sound speed to 0.5 % and 0.3 % (+-3 K and the humidity), the reflector distance
#: to 10 um (a micrometer head)
ACOUSTIC_TOLERANCES = {"sphere_radius": 0.01, "air_density": 0.005, "sound_speed": 0.003}
REFLECTOR_DISTANCE_STD = 10e-6
#: draws of the model amplitude's budget (a sinusoid's peak in the inputs: nearly linear, 100
#: draws give its std to ~7 %), each on a 101-point axis (the peak found to 0.05 %; the value
#: reported is the 2001-point one)
MODEL_DRAWS = 100


def _amplitude_model(pressure, frequency, reflector_distance, mode, sphere_radius, air_density, sound_speed,
                     rho_p, c_p) -> float:
    z = np.linspace(0.0, reflector_distance, 101)
    return float(np.max(np.abs(axial_force(z, pressure, frequency, reflector_distance, mode, sphere_radius,
                                           air_density, sound_speed, rho_p, c_p))))


def model_budgets(sample, p0, p0_std, f, L_r, mode, a, rho, c, rho_p, c_p) -> dict:
    """The model's force amplitude (Monte Carlo, JCGM 101:2008: the measured pressure with its
    std, the sphere, the air) and its wavenumber and stable positions (the reflector distance),
    each with its std and budget."""
    import functools

    from .budget import Input, combine, component, monte_carlo

    def tol(key, value, name):
        given = sample.get(f"{key}_std")
        if isinstance(given, (int, float)) and given >= 0:
            return Input(key, name, "B", value, float(given), f"[sample] {key}_std")
        return Input(key, name, "B", value, ACOUSTIC_TOLERANCES[key] * value,
                     f"assumed {100 * ACOUSTIC_TOLERANCES[key]:g} % (analysis.acoustic ACOUSTIC_TOLERANCES)")

    inputs = [Input("pressure", "acoustic pressure amplitude (measured)", "B", p0, p0_std, "acoustic_pressure_budget"),
              tol("sphere_radius", a, "sphere radius"), tol("air_density", rho, "air density"),
              tol("sound_speed", c, "sound speed in air")]
    model = functools.partial(_amplitude_model, frequency=f, reflector_distance=L_r, mode=mode, rho_p=rho_p, c_p=c_p)
    amp, amp_std, amp_budget = monte_carlo(inputs, model, draws=MODEL_DRAWS, seed=1)
    given = sample.get("reflector_distance_std")
    if isinstance(given, (int, float)) and given >= 0:
        L_std, src = float(given), "[sample] reflector_distance_std"
    else:
        L_std, src = REFLECTOR_DISTANCE_STD, "a micrometer head, 10 um (assumed)"
    kz = mode * math.pi / L_r
    nodes = node_positions(L_r, mode)
    pos = [combine([component("reflector distance", "B", L_r, L_std, x / L_r, src)]) for x in nodes]
    return {"model_force_amplitude_std": amp_std, "model_force_amplitude_budget": amp_budget,
            "model_wavenumber_std": kz * L_std / L_r,
            "model_wavenumber_budget": combine([component("reflector distance", "B", L_r, L_std, -kz / L_r, src)])[1],
            "model_stable_positions_std": [p[0] for p in pos], "model_stable_positions_budget": [p[1] for p in pos]}


# --- image ---------------------------------------------------------------------------------

def track_sphere(image, pixel_size: float) -> tuple[float, float]:
    """(z of the sphere's centre from the source face, source face column) in a side view where
    the source face is dark on the left and the sphere a dark disc: the face edge at the half
    level of the column profile, the sphere by its darkness-weighted centroid. NaN when the
    image shows no sphere or is not finite."""
    img = np.asarray(image, dtype=float)
    if img.ndim != 2 or not np.isfinite(img).all() or not (pixel_size and pixel_size > 0):
        return math.nan, math.nan
    profile = img.mean(axis=0)
    bg = float(np.median(img))
    dark = float(profile.min())
    half = (bg + dark) / 2
    above = profile > half
    if above.all() or not above.any():
        return math.nan, math.nan
    i = int(np.argmax(above))                      # first bright column: the source face edge
    if i == 0:
        return math.nan, math.nan
    edge = i - 1 + (half - profile[i - 1]) / (profile[i] - profile[i - 1])
    j = len(profile) - 1 - int(np.argmax(above[::-1]))   # last bright column: the reflector edge
    inner = img[:, i + 2:max(j - 1, i + 3)]
    w = np.clip((bg - inner) / max(bg - dark, 1e-9), 0.0, 1.0)
    w[w < 0.25] = 0.0
    total = w.sum()
    if total <= 0:
        return math.nan, float(edge)
    cx = (w.sum(axis=0) @ np.arange(inner.shape[1])) / total + i + 2
    return float((cx - edge) * pixel_size), float(edge)


# --- run -----------------------------------------------------------------------------------

def pressure_budget(run, pressure) -> dict:
    """The pressure amplitude (the mean of the microphone's readings) and its budget (GUM,
    JCGM 100:2008): the readings' scatter of the mean (type A) and the chart sensitivity's
    relative std (type B; p = V / (sensitivity x gain), the run's microphone identity: its
    bench file's ``sensitivity_std`` or the driver's assumed chart uncertainty)."""
    from .budget import combine, component, relative, role_identity

    p = np.asarray(pressure, float)
    p0 = float(p.mean())
    comps = [component(f"microphone readings (scatter of the mean of {len(p)})", "A", p0,
                       float(p.std(ddof=1)) / math.sqrt(len(p)) if len(p) > 1 else 0.0, 1.0, "scatter")]
    mic = role_identity(run, "microphone")
    s, s_std = mic.get("sensitivity"), mic.get("sensitivity_std")
    if s and s_std is not None:
        comps.append(relative("microphone sensitivity (calibration chart)", "B", float(s_std) / float(s), p0,
                              str(mic.get("sensitivity_std_source", "bench file")), value=float(s), power=-1.0))
    std, budget = combine(comps)
    return {"acoustic_pressure": p0, "acoustic_pressure_std": std, "acoustic_pressure_budget": budget}


def amplitude_budget(run, fit, z, f_ac, k, z_plumb, kz, z0, wire_length, wire_length_std) -> dict:
    """The fitted force amplitude's budget: the fit (type A), the wire stiffness through its
    length (k = (P_s + P_w / 2) / L, Lambert 2010 sec. 5.5.3: F proportional to 1 / L) and the
    camera's scale (type B: a scale error eps moves every position by eps z and every delta by
    -eps (z - z_plumb); its sensitivity by re-fitting with eps = 1e-3)."""
    from .budget import combine, component, pixel_size_scale, relative

    A = fit["amplitude"]
    comps = [component("sinusoid fit (curve_fit covariance)", "A", A, fit["amplitude_std"], 1.0, "scatter"),
             relative("wire length (wire stiffness)", "B", wire_length_std / wire_length, A,
                      "settings wire_length_uncertainty", value=wire_length, power=-1.0)]
    u_pix, source = pixel_size_scale(run)
    eps = 1e-3
    try:
        moved = fit_sinusoid(np.asarray(z) * (1 + eps), np.asarray(f_ac) + k * eps * (np.asarray(z) - z_plumb),
                             kz, z0)
        comps.append(component("camera pixel size (relative)", "B", 1.0, u_pix, (moved["amplitude"] - A) / eps,
                               source))
    except RuntimeError:
        pass
    std, budget = combine(comps)
    return {"fitted_force_amplitude_std": std, "fitted_force_amplitude_budget": budget}


def analyze_run(run) -> dict:
    s = run.streams
    for name in ("sphere", "delta", "pressure"):
        if name not in s or len(s[name].value) == 0:
            raise ValueError(f"{run.path}: no {name} stream")
    z = np.asarray(s["sphere"].value, float)
    delta = np.asarray(s["delta"].value, float)
    pressure = np.asarray(s["pressure"].value, float)
    n = min(len(z), len(delta), len(pressure))
    if n < 4:
        raise ValueError(f"{run.path}: fewer than four equilibria")
    z, delta, pressure = z[:n], delta[:n], pressure[:n]
    sample = run.meta("sample", {}) or {}
    settings = run.meta("settings", {}) or {}
    rho = float(sample.get("air_density", 1.204))
    c = float(sample.get("sound_speed", 343.2))
    a = float(sample["sphere_radius"])
    rho_p = float(sample.get("sphere_density", 7870.0))
    c_p = float(sample.get("sphere_sound_speed", 5055.3))
    L = float(sample["wire_length"])
    p_s = sphere_weight(a, rho_p, rho)
    p_w = wire_weight(float(sample.get("wire_diameter", 74e-6)), L, float(sample.get("wire_density", 1140.0)), rho)
    k = wire_stiffness(p_s, p_w, L)
    f_wire = wire_force(delta, k)
    f_ac = -f_wire
    sigma_z = float(settings.get("position_uncertainty", 10e-6))
    rel = math.hypot(float(settings.get("wire_length_uncertainty", 1e-3)) / L,
                     float(settings.get("pixel_size_uncertainty", 0.01)))
    # the camera's scale error moves the sphere by u_pix (z - z_plumb) relative to the base, whose
    # offset was taken at the plumb reading: a delta error growing with the distance from it
    u_pix = float(settings.get("pixel_size_uncertainty", 0.01))
    plumb = run.events_of("plumb-sphere")
    z_plumb = float(plumb[0].value) if plumb else float(np.median(z))
    f_std = np.sqrt((k * sigma_z) ** 2 + (f_ac * rel) ** 2 + (k * u_pix * (z - z_plumb)) ** 2)
    f = float(sample["frequency"])
    L_r = float(sample["reflector_distance"])
    mode = int(sample.get("mode", 3))
    p0 = float(np.mean(pressure))
    model = axial_force(z, p0, f, L_r, mode, a, rho, c, rho_p, c_p)
    model_amp = float(np.max(np.abs(axial_force(np.linspace(0, L_r, 2001), p0, f, L_r, mode, a, rho, c,
                                                 rho_p, c_p))))
    kz = mode * math.pi / L_r
    z_curve = np.linspace(0.0, L_r, 241)
    curve = axial_force(z_curve, p0, f, L_r, mode, a, rho, c, rho_p, c_p)
    nodes = node_positions(L_r, mode)
    z0 = min(nodes, key=lambda x: abs(x - float(np.median(z))))
    fit = fit_sinusoid(z, f_ac, kz, z0)
    period = math.pi / fit["wavenumber"]
    stable = fit["stable"] - period * math.floor(fit["stable"] / period)
    stable_positions = [float(x) for x in np.arange(stable, L_r, period) if 0 < x < L_r]
    jumps = run.events_of("jump")
    ends = {e.cycle: e.value for e in run.events_of("jump-end")}
    zones = [[float(e.value), float(ends[e.cycle])] for e in jumps if e.cycle in ends]
    out = {
        "position": z.tolist(), "acoustic_force": f_ac.tolist(), "acoustic_force_std": f_std.tolist(),
        "wire_force": f_wire.tolist(), "delta": delta.tolist(),
        "model_acoustic_force": model.tolist(), "stable_positions": stable_positions,
        "stable_positions_std": stable_position_std(fit, stable_positions, z_plumb, k, sigma_z, u_pix),
        "wire_stiffness": k, "wire_stiffness_small_weight": p_s / L,
        "wire_weight_correction": p_w / (2 * p_s), "sphere_weight": p_s, "wire_weight": p_w,
        "max_acoustic_force": float(np.max(np.abs(f_ac))),
        "max_wire_force": float(k * float(settings.get("delta_max", 6e-3))),
        "fitted_force_amplitude": fit["amplitude"], "fitted_force_amplitude_std": fit["amplitude_std"],
        "fitted_wavenumber": fit["wavenumber"], "fit_rms": fit["rms"],
        "model_force_amplitude": model_amp, "model_wavenumber": kz, "model_stable_positions": nodes,
        "finite_size_factor": finite_size_factor(2 * math.pi * f / c * a), "ka": 2 * math.pi * f / c * a,
        "pressure": p0, "pressure_std": float(np.std(pressure)), "unstable_zones": zones, "jumps": len(jumps),
        "points": int(n), "status": run.status,
    }
    out.update(pressure_budget(run, pressure))
    out.update(amplitude_budget(run, fit, z, f_ac, k, z_plumb, kz, z0, L,
                                float(settings.get("wire_length_uncertainty", 1e-3))))
    out["stable_positions_budget"] = stable_position_budgets(fit, stable_positions, z_plumb, k, sigma_z, u_pix)
    out.update(model_budgets(sample, out["acoustic_pressure"], out["acoustic_pressure_std"], f, L_r, mode, a, rho, c,
                             rho_p, c_p))
    out["model_curve_position"], out["model_curve_force"] = z_curve.tolist(), curve.tolist()
    out.update(_base_sensor_check(run, settings))
    out.update(remeasure_frames(run, z))
    out["units"] = {key: "N" for key in ("acoustic_force", "acoustic_force_std", "wire_force", "model_acoustic_force",
                                         "max_acoustic_force", "max_wire_force", "fitted_force_amplitude",
                                         "fitted_force_amplitude_std", "model_force_amplitude", "sphere_weight",
                                         "wire_weight", "fit_rms")}
    out["units"]["model_curve_force"] = "N"
    out["units"].update({key: "m" for key in ("position", "delta", "stable_positions", "stable_positions_std",
                                              "model_curve_position",
                                              "model_stable_positions", "unstable_zones")})
    out["units"].update({"wire_stiffness": "N/m", "wire_stiffness_small_weight": "N/m", "fitted_wavenumber": "1/m",
                         "model_wavenumber": "1/m", "pressure": "Pa", "pressure_std": "Pa",
                         "acoustic_pressure": "Pa", "acoustic_pressure_std": "Pa", "frame_positions": "m",
                         "frame_position_residual_max": "m", "base_sensor_residual_max": "m",
                         "wire_weight_correction": "", "finite_size_factor": "", "ka": ""})
    return out


def _base_sensor_check(run, settings) -> dict:
    """The base sensor (LC-2440) against the stage where the sensor was in range: their
    difference is constant for a rigid mount; its spread is reported."""
    s = run.streams
    if "base_sensor" not in s or "stage" not in s or len(s["base_sensor"].value) == 0:
        return {"base_source": "stage", "base_sensor_points": 0}
    x = np.asarray(s["base_sensor"].value, float)
    st = np.asarray(s["stage"].value, float)
    n = min(len(x), len(st))
    x, st = x[:n], st[:n]
    inside = np.abs(x) < 0.995 * float(settings.get("base_sensor_range", 6e-3)) / 2     # as the protocol
    if not inside.any():
        return {"base_source": "stage", "base_sensor_points": 0}
    d = (x - st)[inside]
    return {"base_source": "base_sensor", "base_sensor_points": int(inside.sum()),
            "base_sensor_residual_max": float(np.max(np.abs(d - np.median(d))))}


def remeasure_frames(run, z) -> dict:
    """Track the sphere again on the frames the run kept (event ``frame``: the point's index,
    value the nominal pixel size) and compare with the recorded positions."""
    from .runfile import NoFrames, read_frames

    marks = run.events_of("frame")
    if not marks:
        return {"frames": 0}
    try:
        frames, _, _ = read_frames(run.path, "camera")
    except NoFrames:
        return {"frames": 0}
    idx, zs = [], []
    for e, img in zip(marks, frames):
        if 0 <= e.cycle < len(z):
            idx.append(int(e.cycle))
            zs.append(track_sphere(img, float(e.value))[0])
    zs = np.asarray(zs, float)
    res = zs - np.asarray(z, float)[idx] if idx else np.array([])
    return {"frames": len(idx), "frame_points": idx, "frame_positions": zs.tolist(),
            "frame_position_residual_max": float(np.max(np.abs(res))) if len(res) else math.nan}
