"""How honest the reported uncertainties are: z = (reported - truth) / std on the simulated benches.

    python benchmarks/scores.py                         # every scored protocol, seeds 1-5
    python benchmarks/scores.py -p pull-off -p harmonic --seeds 1-3
    python benchmarks/scores.py --set pull-off:cycles=1 # light settings for one protocol
    python benchmarks/scores.py --all-rows              # print every row, not only the bad ones
    python benchmarks/scores.py --light                 # the test's short runs (LIGHT)

Each protocol runs on its in-process simulated bench (simulated clock) through the session API
(``RunRequest(..., sim=True, seed=N)``); the world draws its imperfect parts from the seed and
records its truth in the run file (``simulation_truth``). For every result that has a drawn
truth, ``z = (value - truth) / std`` with ``std`` the result's own reported standard uncertainty.
A result is *bad* when |z| > 3 or when it has no std (missing, zero or not finite). The summary
counts them per protocol and in all, and the results without a ``<result>_budget`` (GUM
components, analysis/budget.py). Exit 1 if nothing was measured or a run failed.

Which result is scored against which truth is the table ``SCORES`` below (result key, std key,
a function of (truth, result) giving the truth: a number, or a list aligned with a list result).
"""
from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Score:
    result: str                      # key in the analysis result (a number or a list)
    std: str | None                  # key of its std (same shape); None: the result has none
    truth: Callable                  # (truth, result) -> number or list aligned with the result


def part(name: str):
    return lambda t, r: t["parts"][name]["true"]


def key(name: str):
    return lambda t, r: t[name]


def _pulloff_cycles(field: str):
    return lambda t, r: [c[field] for c in t["cycles"]][: len(r.get("pull_off_force", []))]


def _pulloff_volume(t, r):
    """The mean of the world's volume over each cycle's wet frames (what the analysis averages)."""
    wet = [f for f in t.get("camera_frames", []) if f.get("view") == "wet" and "volume" in f]
    out, i = [], 0
    for n in r.get("image_frames", []):
        chunk = wet[i:i + int(n)]
        i += int(n)
        out.append(sum(f["volume"] for f in chunk) / len(chunk) if chunk else math.nan)
    return out


def _afm_force(t, r):
    """The world's force law F(RH) at each step's measured humidity (linear interpolation)."""
    import numpy as np

    law = t["force_law"]
    return list(np.interp(r["humidity"], law["humidity"], law["pull_off_force"]))


SCORES: dict[str, list[Score]] = {
    "pull-off": [
        Score("pull_off_force", "pull_off_force_cycle_std", _pulloff_cycles("pull_off_force")),
        Score("rupture_distance", "rupture_distance_std", _pulloff_cycles("rupture_gap")),
        Score("volume", "volume_std", _pulloff_volume),
        Score("receding_angle_top", "receding_angle_top_std",
              lambda t, r: [t["theta_receding_deg"][0]] * len(r["receding_angle_top"])),
        Score("receding_angle_bottom", "receding_angle_bottom_std",
              lambda t, r: [t["theta_receding_deg"][1]] * len(r["receding_angle_bottom"])),
    ],
    "calibrate-beam": [Score("stiffness", "stiffness_std", key("beam_stiffness"))],
    "harmonic": [
        Score("stiffness", "stiffness_std", key("stiffness")),
        Score("damping", "damping_std", key("damping")),
        Score("mass", "mass_std", key("mass")),
        Score("image_gap", "image_gap_std", key("gap")),
        Score("image_volume", "image_volume_std", key("volume")),
        *(Score(f"image_contact_angle_{s}", f"image_contact_angle_{s}_std", key("camera_contact_angle"))
          for s in ("top_left", "top_right", "bottom_left", "bottom_right")),
    ],
    "lateral-static": [Score("lateral_stiffness", "lateral_stiffness_std", key("lateral_stiffness"))],
    "lateral-dynamic": [Score("tau_c", "tau_c_std", key("tau_c"))],
    "calibrate-shuttle": [
        Score("stiffness", "stiffness_std", key("shuttle_stiffness")),
        Score("stiffness_resonance", "stiffness_resonance_std", key("shuttle_stiffness")),
        Score("stiffness_force", "stiffness_force_std", key("shuttle_stiffness")),
        Score("sensor_scale", "sensor_scale_std", part("shuttle_sensor_scale")),
    ],
    "calibrate-camera": [Score("pixel_size", "pixel_size_std", key("pixel_size"))],
    "calibrate-displacement-sensor": [Score("scale", "scale_std", part("shift_sensor_scale"))],
    "afm-pull-off": [
        Score("pull_off_force", "pull_off_force_std", _afm_force),
        Score("cantilever_stiffness", "cantilever_stiffness_std", key("stiffness")),
        Score("deflection_sensitivity", "deflection_sensitivity_std", key("sensitivity")),
    ],
    "calibrate-lever": [
        Score("cantilever_stiffness", "cantilever_stiffness_std", key("stiffness")),
        Score("deflection_sensitivity", "deflection_sensitivity_std", key("sensitivity")),
    ],
    "acoustic-wire": [
        Score("acoustic_pressure", "acoustic_pressure_std", key("pressure_amplitude")),
        Score("fitted_force_amplitude", "fitted_force_amplitude_std", key("force_amplitude")),
        Score("stable_positions", "stable_positions_std", key("stable_positions")),
    ],
    "capillary-rise": [
        Score("static_angle", "static_angle_std", key("theta_s_deg")),
        Score("equilibrium_height", "equilibrium_height_std", key("jurin_height")),
    ],
    "calibrate-force-sensor": [
        Score("resonance", "resonance_std", part("ft_resonance")),
        Score("damping_ratio", "damping_ratio_std", part("ft_damping_ratio")),
        Score("sensitivity", "sensitivity_std", part("ft_sensitivity")),
    ],
    "calibrate-flexure": [
        Score(k, f"{k}_std", key(k)) for k in
        ("stiffness_z", "stiffness_x", "hysteresis_z", "hysteresis_x", "cross_talk_zx", "cross_talk_xz")
    ],
    "shock-absorber": [
        Score(k, f"{k}_std", key(k)) for k in
        ("threshold_force_axial", "stiffness_axial", "hysteresis_axial",
         "threshold_force_radial", "stiffness_radial", "hysteresis_radial")
    ],
    "contact-angle-hysteresis": [
        Score(k, f"{k}_std", key(k)) for k in ("advancing_angle", "receding_angle", "hysteresis")
    ],
    "gripper-feeding": [Score("bond_number", "bond_number_std", key("bond_number"))],
    "granular-evaporation": [
        Score(f"evaporation.{k}", f"evaporation.{k}_std", lambda t, r, k=k: t["evaporation"][k]) for k in
        ("rate", "rate_water_content", "critical_water_content", "equilibrium_water_content",
         "falling_rate_time_constant")
    ] + [
        Score("evaporation.critical_time", "evaporation.critical_time_std",
              lambda t, r: t["evaporation"]["critical_time"] - t["wetting_time"]),
        Score("evaporation.initial_water_content", "evaporation.initial_water_content_std",
              key("initial_water_content")),
    ],
}


#: short runs for the test's table (tests/test_scores_table.py, ``--light``): few cycles, coarse
#: but honest sampling; every scored result still comes out
LIGHT: dict[str, dict] = {
    "pull-off": {"cycles": 1, "dwell": 0.05, "approach_speed": 1e-3, "retract_speed": 1e-3, "travel_speed": 5e-3},
    "harmonic": {"frequencies": "50:1000:3", "min_duration": 0.05, "cycles": 3, "settle_cycles": 1},
    "lateral-static": {"shifts": "0um:60um:3", "settle": 0.1, "record_time": 0.1},
    "lateral-dynamic": {"repeats": 1, "record_time": 1.0},
    "calibrate-beam": {"masses": "0,10mg,20mg", "samples": 10, "settle": 0.05},
    "calibrate-shuttle": {"ring_time": 1.0, "force_time": 1.2},
    "calibrate-camera": {"frames": 3},
    "calibrate-force-sensor": {"steps": 2},
    "afm-pull-off": {"humidities": "50", "cycles": 1, "thermal_time": 0.2},
    "calibrate-lever": {"thermal_time": 0.2},
    "acoustic-wire": {"return_sweep": False, "step": 1.2e-3},
    "calibrate-displacement-sensor": {"steps": "0um:90um:4", "approach": 2e-5, "settle": 0.02, "record_time": 0.05},
    # fewer masses than the default five leave its fit with too few degrees of freedom for an
    # honest std (4 masses: 3 of 30 results beyond 3 sigma): the default settings
    "calibrate-flexure": {},
    "shock-absorber": {"cycles": 1},
    "contact-angle-hysteresis": {"images": 3},
    "gripper-feeding": {"dips": 1, "images": 3},
    # the column has settled well before 0.9 s in every drawn tube (same z as the default 1.5 s
    # over seeds 1-5), and its fit costs in proportion to the record
    "capillary-rise": {"max_duration": 0.9},
    # a simulated day, weighed every 10 min and filmed every 20 (the world's drying is exact
    # between samples: coarse sampling costs resolution only); tests/short_runs.py's run
    "granular-evaporation": {"mass_interval": 600, "frame_interval": 1200},
}


def _get(d: dict, k: str | None):
    """``d[k]``; a dotted key reaches into nested results (``evaporation.rate``)."""
    if k is None:
        return None
    for part in k.split("."):
        d = d.get(part) if isinstance(d, dict) else None
    return d


def score_run(protocol: str, result: dict, truth: dict) -> list[dict]:
    """The rows (protocol, result, index, value, truth, std, z) of one analysed run."""
    rows = []
    for s in SCORES.get(protocol, []):
        value = _get(result, s.result)
        if value is None:
            continue
        try:
            want = s.truth(truth, result)
        except (KeyError, TypeError, IndexError):
            continue
        std = _get(result, s.std)
        if s.std and std is None and _get(result, f"{s.result}_resolution") is not None:
            std = None                       # a resolution alone is not a std: reported as missing
        values = value if isinstance(value, list) else [value]
        wants = want if isinstance(want, list) else [want] * len(values)
        stds = std if isinstance(std, list) else [std] * len(values)
        for i, (v, w, e) in enumerate(zip(values, wants, stds)):
            if not isinstance(v, (int, float)) or not isinstance(w, (int, float)) or not math.isfinite(w):
                continue
            ok_std = isinstance(e, (int, float)) and math.isfinite(e) and e > 0
            z = (v - w) / e if ok_std else math.nan
            rows.append({"protocol": protocol, "result": s.result + (f"[{i}]" if isinstance(value, list) else ""),
                         "value": float(v), "truth": float(w), "std": float(e) if ok_std else math.nan, "z": z,
                         "budget": bool(_get(result, f"{s.result}_budget"))})
    return rows


def run_one(protocol: str, seed: int, out_dir: str, overrides: dict) -> tuple[list[dict], str]:
    """Run and analyse one protocol with one seed; (rows, problem or '')."""
    from capillab.daq.errors import ConfigError
    from capillab.daq.output import clean
    from capillab.daq.session import RunRequest, run_session

    try:
        outcome = run_session(RunRequest(protocol, sim=True, seed=seed, out_dir=out_dir, assume_yes=True,
                                         overrides=overrides))
    except ConfigError as exc:
        return [], f"not run: {str(exc)[:100]}"
    return score_outcome(protocol, seed, outcome.status, outcome.reason, outcome.analysis_error,
                         clean(outcome.analysis), outcome.run_file)


def score_outcome(protocol: str, seed: int, status: str, reason: str, analysis_error: str | None,
                  analysis: dict | None, run_file) -> tuple[list[dict], str]:
    """The rows of one finished run scored against the truth its run file keeps; (rows,
    problem or '')."""
    import json

    import h5py

    if status != "completed":
        return [], f"run {status}: {(reason or '')[:100]}"
    if analysis_error:
        return [], f"analysis: {analysis_error[:100]}"
    with h5py.File(run_file, "r") as f:
        raw = f.attrs.get("simulation_truth")
    if raw is None:
        return [], "no simulation_truth in the run file"
    rows = score_run(protocol, analysis or {}, json.loads(raw))
    for r in rows:
        r["seed"] = seed
    return rows, ""


def table(protocols, seeds, settings) -> tuple[list[dict], list[str]]:
    """Every (protocol, seed) run scored: (rows, problems); ``settings(protocol)`` its overrides."""
    import tempfile

    rows: list[dict] = []
    problems: list[str] = []
    with tempfile.TemporaryDirectory() as out:
        for proto in protocols:
            for seed in seeds:
                r, problem = run_one(proto, seed, out, settings(proto))
                if problem:
                    problems.append(f"{proto} seed {seed}: {problem}")
                rows.extend(r)
    return rows, problems


def parse_seeds(text: str) -> list[int]:
    out = []
    for piece in text.split(","):
        a, _, b = piece.partition("-")
        out.extend(range(int(a), int(b) + 1) if b else [int(a)])
    return out


def parse_sets(items: list[str]) -> dict[str, dict]:
    from capillab.daq.settings import parse_set_options

    per: dict[str, list[str]] = {}
    for item in items:
        proto, _, kv = item.partition(":")
        per.setdefault(proto, []).append(kv)
    return {p: parse_set_options(kvs) for p, kvs in per.items()}


def bad(row: dict) -> bool:
    return not math.isfinite(row["z"]) or abs(row["z"]) > 3


def main(argv=None) -> int:
    import argparse
    import logging

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("-p", "--protocol", action="append", help="a protocol to score (repeat; default: all)")
    p.add_argument("--seeds", default="1-5", help="seeds, e.g. 1-5 or 1,3,7 (default 1-5)")
    p.add_argument("--set", action="append", default=[], metavar="PROTOCOL:KEY=VALUE",
                   help="a setting for one protocol's runs (repeat)")
    p.add_argument("--all-rows", action="store_true", help="print every row, not only the bad ones")
    p.add_argument("--light", action="store_true", help="the short settings of tests/test_scores_table.py (LIGHT)")
    args = p.parse_args(argv)
    logging.getLogger("capillab").setLevel(logging.ERROR)
    protocols = args.protocol or list(SCORES)
    unknown = [x for x in protocols if x not in SCORES]
    if unknown:
        p.error(f"no scores for {', '.join(unknown)} (scored: {', '.join(SCORES)})")
    seeds = parse_seeds(args.seeds)
    sets = parse_sets(args.set)
    rows, problems = table(protocols, seeds, lambda proto: ({**LIGHT.get(proto, {})} if args.light else {})
                           | sets.get(proto, {}))
    print(f"{'protocol':26s} {'result':34s} {'seed':>4s} {'value':>13s} {'truth':>13s} {'std':>11s} {'z':>9s}")
    for r in rows:
        if args.all_rows or bad(r):
            print(f"{r['protocol']:26s} {r['result']:34s} {r['seed']:4d} {r['value']:13.6g} {r['truth']:13.6g} "
                  f"{r['std']:11.3g} {r['z']:9.2f}")
    print()
    print(f"{'protocol':26s} {'results':>7s} {'|z|>3':>6s} {'no std':>6s} {'max |z|':>8s} {'no budget':>9s}")
    for proto in protocols:
        mine = [r for r in rows if r["protocol"] == proto]
        zs = [abs(r["z"]) for r in mine if math.isfinite(r["z"])]
        print(f"{proto:26s} {len(mine):7d} {sum(z > 3 for z in zs):6d} "
              f"{sum(not math.isfinite(r['z']) for r in mine):6d} {max(zs, default=math.nan):8.2f} "
              f"{sum(not r['budget'] for r in mine):9d}")
    n_big = sum(math.isfinite(r["z"]) and abs(r["z"]) > 3 for r in rows)
    n_none = sum(not math.isfinite(r["z"]) for r in rows)
    n_unbudgeted = sum(not r["budget"] for r in rows)
    print(f"{'all':26s} {len(rows):7d} {n_big:6d} {n_none:6d} {'':8s} {n_unbudgeted:9d}")
    print(f"bad (|z| > 3 or no std): {n_big + n_none} of {len(rows)}; without a budget: {n_unbudgeted}")
    for problem in problems:
        print("FAILED:", problem)
    if not rows:
        print("nothing measured")
        return 1
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
