"""Analysis of a pull-off run (Lambert 2010, sec. 5.2.1, 5.4): per cycle the pull-off force (the largest
attractive force before rupture, as a positive magnitude) and the rupture distance, with
the separation corrected for the beam deflection; beside them the non-pinned meniscus
model's pull-off force and rupture distance for the recorded sample (4.2.3, 4.3.3).
"""
from __future__ import annotations

import copy
import functools
import math

import numpy as np

from . import nonpinned
from .budget import Input, combine, component, monte_carlo, sample_input, versus_model
from .closed_form import israelachvili_force
from .errors import ModelError
from .liquids import liquid as find_liquid
from .model_cache import disk_memo
from .runfile import Run


def separation(position, deflection, contact_position):
    """Gap between the solids: stage travel beyond contact minus the beam deflection."""
    return np.asarray(position) - contact_position - np.asarray(deflection)


def analyze_cycles(t, force, deflection, t_pos, position, events,
                   completed_only: bool = False) -> list[dict]:
    """Per-cycle figures from the streams and the contact/retract/rupture events.

    ``completed_only`` (a file whose writer never closed it): only cycles whose ``retracted``
    event is recorded and whose streams go on past it, so a cycle cut by a crash is left out."""
    pos = np.interp(t, t_pos, position)
    cycles = sorted({e.cycle for e in events if e.cycle >= 0})
    data_end = min(t[-1], t_pos[-1]) if len(t) and len(t_pos) else -math.inf
    out = []
    for c in cycles:
        ev = {e.kind: e.time for e in events if e.cycle == c}
        if completed_only and not ("retracted" in ev and data_end >= ev["retracted"]):
            continue
        if "contact" not in ev or "retract" not in ev:
            continue
        dwell = (t >= ev["contact"]) & (t <= ev["retract"])
        if not np.any(dwell):
            continue
        contact_position = float(np.median((pos - deflection)[dwell]))
        end = ev.get("rupture", ev.get("retracted", t[-1]))
        window = (t >= ev["retract"]) & (t <= end)
        if not np.any(window):
            continue
        i_peak = int(np.argmin(np.where(window, force, np.inf)))
        gap = separation(pos, deflection, contact_position)
        start = ev.get("approach", ev["contact"])
        stop = ev.get("retracted", end)
        paused = any(e.kind == "pause" and start <= e.time <= stop for e in events)
        # the sampled peak misses part of a sharp one by at most the force change to the next
        # sample on either side (a loaded machine samples less often)
        near = force[max(i_peak - 1, 0):i_peak + 2]
        resolution = float(np.max(np.abs(np.diff(near)))) if len(near) > 1 else 0.0
        row = {"cycle": c, "pull_off_force": float(-force[i_peak]), "paused": paused,
               "pull_off_force_resolution": resolution,
               "pull_off_separation": float(gap[i_peak]), "contact_position": contact_position,
               "ruptured": "rupture" in ev}
        if "rupture" in ev:
            # the bridge breaks where the force jumps back towards zero while the stage hardly
            # moves: the last sample before the first rise per unit of stage travel of at
            # least half the largest one, between the peak and the rupture event. Per unit of
            # travel, not per sample, so a pause in the sampling (a long gap between two
            # samples of the smooth decline) is not taken for the jump; the beam then relaxes
            # over a few samples.
            idx = np.nonzero(window)[0]
            idx = idx[idx >= i_peak]
            # the stage holds for each camera frame, taken only while the bridge holds: the
            # rupture comes after the cycle's last frame (a hold is no travel, its force drift
            # no jump)
            held = [e.time for e in events if e.cycle == c and e.kind == "frame" and e.time <= end]
            if held:
                idx = idx[t[idx] >= max(held)]
            if len(idx) > 1:
                # per unit of travel, but never less than the typical travel per sample: a
                # stage starting from a hold (a camera frame) moves nanometres between its
                # first samples, and the force noise over them is no jump
                travel = np.abs(np.diff(pos[idx]))
                travel = np.maximum(travel, max(float(np.median(travel)), 1e-9))
                steep = np.diff(force[idx]) / travel
                # the bridge's pull at least halves from one sample to the next only where it
                # breaks (a sampling stall over the rupture spreads the jump over much travel,
                # and the per-travel rule alone then picks a wrong place)
                # (it marks where to look; the jump is the steepest rise of the few samples
                # up to there, by the same rule: the beam relaxes over them)
                halved = np.nonzero((force[idx][:-1] < 0) & (force[idx][1:] > 0.5 * force[idx][:-1]))[0]
                if len(halved):
                    lo = max(int(halved[0]) - 3, 0)
                    near = steep[lo:halved[0] + 1]
                    first = lo + int(np.nonzero(near >= 0.5 * near.max())[0][0])
                else:
                    first = np.nonzero(steep >= 0.5 * steep.max())[0][0]
                jump = int(idx[first])
                row["rupture_distance"] = float(gap[jump])
                # the bracket: the bridge held at this sample and had broken by the next one
                row["rupture_bracket"] = float(abs(pos[jump + 1] - pos[jump])) if jump + 1 < len(pos) else math.nan
            else:
                row["rupture_distance"] = math.nan
        else:
            row["rupture_distance"] = math.nan
        out.append(row)
    return out


def model_for_sample(sample: dict) -> dict:
    """The meniscus model's pull-off force and rupture distance for the recorded sample, each
    with its std and budget from the sample's tolerances (``model_budgets``)."""
    liq = find_liquid(sample["liquid"])
    args = (float(sample.get("surface_tension", liq.surface_tension)), float(sample["gripper_radius"]),
            float(sample["volume"]), math.radians(float(sample["theta_gripper_deg"])),
            math.radians(float(sample["theta_component_deg"])))
    out = dict(_sample_model(*args))
    if math.isfinite(out.get("model_pull_off_force", math.nan)):
        out.update(copy.deepcopy(model_budgets(sample_inputs(sample, *args), out["model_rupture_distance"])))
    return out


def sample_inputs(sample: dict, gamma, radius, volume, th1, th2) -> tuple[Input, ...]:
    """The model's five inputs with their tolerances ([sample] ``<key>_std``, else
    analysis.budget.SAMPLE_TOLERANCES); angles in radians."""
    deg = math.pi / 180.0
    return (sample_input(sample, "surface_tension", "surface tension", gamma, "surface_tension"),
            sample_input(sample, "gripper_radius", "gripper radius", radius, "radius"),
            sample_input(sample, "volume", "liquid volume", volume, "volume"),
            sample_input(sample, "theta_gripper_deg", "contact angle on the gripper", th1, "theta", deg),
            sample_input(sample, "theta_component_deg", "contact angle on the component", th2, "theta", deg))


#: Monte Carlo draws of the pull-off model's budget: the force at contact costs ~8 ms a solve,
#: so 64 draws (~0.5 s, once per sample: memoised) resolve its std to ~9 % (1 / sqrt(2 x 63))
MODEL_DRAWS = 64


def _force_at_contact(surface_tension, gripper_radius, volume, theta_gripper_deg, theta_component_deg) -> float:
    sol = nonpinned.solve_meniscus(nonpinned.Sphere(gripper_radius), 0.0, volume, surface_tension,
                                   theta_gripper_deg, theta_component_deg)
    return -sol.force


def _israelachvili(surface_tension, gripper_radius, theta_gripper_deg, theta_component_deg) -> float:
    return -israelachvili_force(gripper_radius, surface_tension, theta_gripper_deg, theta_component_deg)


_MODEL_CODE = ("capillab.analysis.pulloff", "capillab.analysis.nonpinned", "capillab.analysis.budget",
               "capillab.analysis.closed_form")


@functools.lru_cache(maxsize=64)
@disk_memo("pull-off", _MODEL_CODE)
def model_budgets(inputs: tuple[Input, ...], rupture: float) -> dict:
    """The model's pull-off force (Monte Carlo through the meniscus solver, JCGM 101:2008) and
    rupture distance with std and budget. The rupture distance traces the meniscus to its fold
    (~0.4 s a solve, too dear to draw): its sensitivities are those of the rupture criterion of
    G. Lian, C. Thornton, M. J. Adams, "A theoretical study of the liquid bridge forces between
    two rigid spherical bodies", J. Colloid Interface Sci. 161 (1993) 138-147:
    D = (1 + (theta1 + theta2) / 4) V^(1/3), applied to the solver's D."""
    force, f_std, f_budget = monte_carlo(list(inputs), _force_at_contact, draws=MODEL_DRAWS, seed=1)
    out = {"model_pull_off_force": force, "model_pull_off_force_std": f_std,
           "model_pull_off_force_budget": f_budget}
    out["model_israelachvili_force"], out["model_israelachvili_force_std"], out["model_israelachvili_force_budget"] = \
        monte_carlo([i for i in inputs if i.key != "volume"], _israelachvili, draws=400, seed=1)
    if math.isfinite(rupture):
        by = {i.key: i for i in inputs}
        th = 1.0 + (by["theta_gripper_deg"].value + by["theta_component_deg"].value) / 4.0
        sens = {"volume": rupture / (3.0 * by["volume"].value), "theta_gripper_deg": rupture / (4.0 * th),
                "theta_component_deg": rupture / (4.0 * th)}
        comps = [component(by[k].name, by[k].kind, by[k].value, by[k].std, v,
                           by[k].source + "; sensitivity from Lian et al. 1993") for k, v in sens.items()]
        out["model_rupture_distance_std"], out["model_rupture_distance_budget"] = combine(comps)
    return out


@functools.lru_cache(maxsize=64)
@disk_memo("pull-off", _MODEL_CODE)
def _sample_model(gamma: float, radius: float, volume: float, th1: float, th2: float) -> dict:
    # the model depends on these five numbers alone, and tracing the branch to its fold is
    # the costliest step of a pull-off's analysis: a campaign's runs share their samples
    sphere = nonpinned.Sphere(radius)
    out = {"model_israelachvili_force": -israelachvili_force(radius, gamma, th1, th2)}
    try:
        sol = nonpinned.solve_meniscus(sphere, 0.0, volume, gamma, th1, th2)
        out["model_pull_off_force"] = -sol.force
        out["model_rupture_distance"] = nonpinned.rupture_distance(sphere, volume, gamma, th1, th2)
    except ModelError as exc:
        out["model_pull_off_force"] = math.nan
        out["model_rupture_distance"] = math.nan
        out["model_error"] = str(exc)
    return out


def _deflection_at(force, deflection) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Force times and values with the deflection on the same samples. The two are sampled
    together; in a file whose writer died one may be longer (cut to the shorter), and if their
    times differ the deflection is interpolated at the force times."""
    n = min(len(force.time), len(deflection.time))
    t, f = force.time[:n], force.value[:n]
    td, d = deflection.time[:n], deflection.value[:n]
    if not np.array_equal(t, td):
        d = np.interp(t, td, d)
    return t, f, d


#: lost motion of a leadscrew stage between its motor encoder and its platform on the reversal
#: from approach to retract: 2 um for the M-126 on a C-863 (assumed: no datasheet figure found;
#: simulators/bench.py SCREW_BACKLASH); none for a piezo flexure stage measured on its platform
SCREW_BACKLASH = {"C-863": 2e-6}


def rupture_budgets(run, cycles: list[dict]) -> dict:
    """Each cycle's rupture-distance std and budget: the sampling bracket (the rupture lies
    between the last bridged and the first broken sample: one-sided rectangular, std
    bracket/sqrt(3) about the last bridged one) and the stage's lost motion on the reversal
    (rectangular, half-width the backlash: the bench file's ``backlash`` on the stage, else the
    model's figure). A bracket wider than the run's ``max_blind_travel`` is flagged."""
    from .budget import bench_instrument, combine, component

    stage = bench_instrument(run, "stage")
    if isinstance(stage.get("backlash"), (int, float)):
        backlash, b_source = float(stage["backlash"]), "bench file [instruments.stage] backlash"
    else:
        model = str(stage.get("model", ""))
        backlash = SCREW_BACKLASH.get(model, 0.0)
        b_source = (f"{model} leadscrew backlash {backlash * 1e6:g} um (assumed, no datasheet figure)"
                    if backlash else f"{model or 'stage'}: no backlash (sensor on the platform)")
    blind = float((run.meta("settings", {}) or {}).get("max_blind_travel", math.inf) or math.inf)
    stds, budgets, flags = [], [], []
    for c in cycles:
        d, b = c["rupture_distance"], c.get("rupture_bracket", math.nan)
        if not math.isfinite(d):
            stds.append(math.nan)
            budgets.append([])
            continue
        comps = [component("sampling bracket (last bridged to first broken sample)", "B", b,
                           b / math.sqrt(3.0) if math.isfinite(b) else 0.0, 1.0, "sampling")]
        if backlash:
            comps.append(component("stage lost motion on the reversal", "B", backlash, backlash / math.sqrt(3.0),
                                   1.0, b_source))
        std, comps = combine(comps)
        stds.append(std)
        budgets.append(comps)
        if math.isfinite(b) and b > blind:
            flags.append(f"cycle {c['cycle']}: rupture bracket {b * 1e6:.1f} um wider than max_blind_travel")
    out = {"rupture_distance_std": stds, "rupture_distance_budget": budgets}
    if flags:
        out["rupture_flags"] = flags
    return out


def beam_stiffness(run) -> tuple[float, float, str, list[str]]:
    """(k, relative std, source, flags) of the beam behind the ``force`` role (F = k x
    deflection): its recorded identity (the figures the driver used, a calibrate-beam file's
    included); in a file without identities (an older writer that died before the end of its
    run) the bench file's ``stiffness`` and ``stiffness_std``, flagged. A stiffness the bench
    file took from a calibration file is in neither: its std is then the assumed nominal
    tolerance (analysis.budget.SAMPLE_TOLERANCES), flagged, and k the ratio force / deflection
    of the streams (the driver's own product). NaN k: the force instrument is no beam."""
    from .budget import SAMPLE_TOLERANCES, bench_quantity, instrument_figures, role_name

    beam, where = instrument_figures(run, "force")
    if where == "identity":
        k, std = float(beam.get("stiffness", math.nan) or math.nan), float(beam.get("stiffness_std", 0.0) or 0.0)
        source = str(beam.get("calibration") or "bench file [instruments.force] stiffness_std")
        return k, std / k if k > 0 else math.nan, source, []
    name = role_name(run, "force")
    if beam.get("driver") != "cantilever":
        return math.nan, math.nan, "", []
    missing = "the run file holds no instrument identities (its writer stopped before the end of the run)"
    k = bench_quantity(beam, "stiffness", "N/m")
    if k and not beam.get("calibration_file"):
        std = bench_quantity(beam, "stiffness_std", "N/m") or 0.0      # the driver's default: none
        note = f" ({beam['calibration']})" if beam.get("calibration") else ""
        return (k, std / k, f"bench file [instruments.{name}] stiffness_std{note}",
                [f"{missing}: the beam stiffness and its std are the bench file's [instruments.{name}]"])
    _mode, rel, why = SAMPLE_TOLERANCES["stiffness"]
    given = f"calibration file {beam['calibration_file']}" if beam.get("calibration_file") else "no stiffness"
    return (_stiffness_from_streams(run), rel, f"{why}; the run's own figure was not recorded",
            [f"{missing} and its bench file gives the beam's stiffness as {given}: the stiffness's std "
             f"is unknown, {rel * 100:g} % assumed"])


def _stiffness_from_streams(run) -> float:
    """The beam stiffness the driver used: |force / deflection| over the samples of the larger
    deflections (F = -k x deflection, sampled together); NaN without them."""
    s = run.streams
    if "force" not in s or "deflection" not in s:
        return math.nan
    _, f, d = _deflection_at(s["force"], s["deflection"])
    big = np.abs(d) > 0.5 * np.max(np.abs(d), initial=0.0)
    return float(np.median(np.abs(f[big] / d[big]))) if np.any(big & (d != 0)) else math.nan


def force_budgets(run, cycles: list[dict]) -> dict:
    """Each cycle's pull-off force std and budget: the beam stiffness (F = k x deflection: its
    relative std from ``beam_stiffness``, the recorded identity's, a calibrate-beam file's or the
    bench file's tolerance) and the sampled peak's resolution (the peak lies within the force
    change to the next sample: rectangular, std resolution/sqrt(3)). ``instrument_flags`` says
    where a figure had to be taken from elsewhere than the run's recorded identities."""
    from .budget import combine, component

    k, k_rel, source, flags = beam_stiffness(run)
    stds, budgets = [], []
    for c in cycles:
        f = c["pull_off_force"]
        comps = [component("peak resolution (force change to the next sample)", "B", c["pull_off_force_resolution"],
                           c["pull_off_force_resolution"] / math.sqrt(3.0), 1.0, "sampling")]
        if math.isfinite(k) and k > 0 and math.isfinite(k_rel):
            comps.append(component("beam stiffness", "B", k, k_rel * k, f / k, source))
        std, comps = combine(comps)
        stds.append(std)
        budgets.append(comps)
    out = {"pull_off_force_cycle_std": stds, "pull_off_force_budget": budgets}
    if flags:
        out["instrument_flags"] = flags
    return out


def analyze_run(run: Run) -> dict:
    s = run.streams
    for name in ("force", "deflection", "stage_position"):
        if name not in s or len(s[name].time) == 0:
            raise ValueError(f"{run.path}: stream {name!r} is missing or empty")
    unfinished = bool(getattr(run, "unfinished", False))
    t, force, deflection = _deflection_at(s["force"], s["deflection"])
    cycles = analyze_cycles(t, force, deflection, s["stage_position"].time, s["stage_position"].value,
                            run.events, completed_only=unfinished)
    sample = run.meta("sample", {}) or {}
    result = {
        "status": run.status,
        "cycles": len(cycles),
        "pull_off_force": [c["pull_off_force"] for c in cycles],
        "pull_off_force_resolution": [c["pull_off_force_resolution"] for c in cycles],
        "rupture_distance": [c["rupture_distance"] for c in cycles],
        **rupture_budgets(run, cycles),
        **force_budgets(run, cycles),
        "pull_off_separation": [c["pull_off_separation"] for c in cycles],
        "contact_position": [c["contact_position"] for c in cycles],
        "paused_cycles": [c["cycle"] for c in cycles if c["paused"]],
    }
    if unfinished:
        started = {e.cycle for e in run.events if e.cycle >= 0}
        result["unfinished"] = True
        result["incomplete_cycles"] = len(started) - len(cycles)
    if sample:
        result.update(model_for_sample(sample))
        if sample.get("gripper_radius") and sample.get("liquid"):
            from .pulloff_frames import UNITS, per_cycle  # the image pipeline loads only here

            result.update(per_cycle(run, [c["cycle"] for c in cycles], sample))
            result.setdefault("units", {}).update(UNITS)
    result.update(versus_model(result, "pull_off_force", "pull_off_force_cycle_std", "model_pull_off_force"))
    forces = np.array(result["pull_off_force"])
    if len(forces):
        result["pull_off_force_mean"] = float(forces.mean())
        # the scatter between cycles: one cycle has none to show (None, not a zero std)
        result["pull_off_force_std"] = float(forces.std(ddof=1)) if len(forces) > 1 else None
    result["units"] = {**result.get("units", {}), "pull_off_force": "N", "rupture_distance": "m",
                       "pull_off_separation": "m", "contact_position": "m", "model_pull_off_force": "N",
                       "rupture_distance_std": "m", "pull_off_force_cycle_std": "N",
                       "model_rupture_distance": "m", "model_israelachvili_force": "N",
                       "pull_off_force_mean": "N", "pull_off_force_std": "N",
                       "pull_off_force_resolution": "N"}
    return result
