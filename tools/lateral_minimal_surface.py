"""Regenerate simulators/lateral_minimal_surface.json: the lateral world's restoring force,
tabulated once from Surface Evolver minimal surfaces (K. Brakke, Surface Evolver manual 2.70)
through capillab.analysis.evolver.

    python tools/lateral_minimal_surface.py [--quick] [--out FILE]

The bridge: a pinned meniscus of volume pi R^2 h between two equal circular pads of radius R,
gap h, the upper pad shifted by s (Lambert 2010, sec. 4.3.5, fig. 4.28). In units of gamma
and R its force depends on h/R and s/h only, so one table serves every pad size and liquid:
f = F / (gamma R) (along +s: negative, restoring) and kappa = k h / (gamma R) with k = -dF/ds
(eq. 4.61 gives kappa = pi at s = 0, eq. 4.58 gives f as a function of s/h alone). Each entry
is the Richardson-extrapolated energy difference over three refinement levels, with its
discretisation uncertainty. The finite-difference step is 2 % of the gap (a step in units of
R would bias the thin bridges' second difference by 3/16 (delta/h)^2).

The table is what the simulated world takes as its physics; the analysis it tests uses the
closed forms (4.58, 4.61), which are not minimal surfaces (Lambert 2010, p. on fig. 4.29).
Exits 1 when a point failed.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from capillab.analysis import evolver as ev
from capillab.analysis.errors import ModelError

GAP_RATIOS = (0.1, 0.15, 0.2, 0.3, 0.45, 0.7, 1.0)          # h / R
SHIFT_RATIOS = tuple(round(0.1 * i, 10) for i in range(13))   # s / h, 0 to 1.2
OUT = Path(__file__).resolve().parent.parent / "simulators" / "lateral_minimal_surface.json"


def schedule_for(gap_ratio: float, quick: bool) -> ev.Schedule:
    """More segments for thin bridges (their rim is long against the gap), the step 2 % of h."""
    segments = 24 if gap_ratio < 0.3 else 16
    return ev.Schedule(segments=8 if quick else segments, levels=2 if quick else 3,
                       delta=0.02 * gap_ratio, timeout=600)


def point(gap_ratio: float, shift_ratio: float, sched: ev.Schedule) -> dict:
    """One minimal surface with R = 1, gamma = 1 (the table's units)."""
    pad = ev.Pad("circle", 1.0)
    h = gap_ratio
    r = ev.evolve(ev.Bridge(pad, pad, h, math.pi * h, 1.0, shift=shift_ratio * h), sched,
                  fd=("shift",))
    f, k = r.fd["shift"]["force"], r.fd["shift"]["stiffness"]
    return {"force": f.value, "force_u": f.uncertainty, "stiffness": k.value * h,
            "stiffness_u": k.uncertainty * h, "mesh_force": r.force_x.value, "seconds": r.seconds}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse meshes (a check of the script)")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    program = ev.find_evolver()
    rows = {k: [] for k in ("force", "force_u", "stiffness", "stiffness_u", "mesh_force")}
    failed, seconds = 0, 0.0
    for hr in GAP_RATIOS:
        sched = schedule_for(hr, args.quick)
        row = {k: [] for k in rows}
        for sr in SHIFT_RATIOS:
            try:
                p = point(hr, sr, sched)
            except ModelError as exc:
                print(f"h/R {hr:g} s/h {sr:g}: failed: {exc}", file=sys.stderr)
                failed += 1
                p = dict.fromkeys(rows, math.nan) | {"seconds": 0.0}
            seconds += p.pop("seconds")
            for k in rows:
                row[k].append(p[k])
            print(f"h/R {hr:5.2f} s/h {sr:4.2f}: f {p['force']:+.6f} +- {p['force_u']:.1e}  "
                  f"kappa {p['stiffness']:.5f} +- {p['stiffness_u']:.1e}", flush=True)
        for k in rows:
            rows[k].append(row[k])
    table = {
        "what": "lateral restoring force of a pinned bridge (volume pi R^2 h) between equal circular pads "
                "of radius R, gap h, shifted by s: minimal surfaces by Surface Evolver",
        "generated_by": "tools/lateral_minimal_surface.py" + (" --quick" if args.quick else ""),
        "evolver": ev.evolver_version(program),
        "schedules": {str(hr): vars(schedule_for(hr, args.quick)) for hr in GAP_RATIOS},
        "units": {"force": "F / (gamma R), along +s", "stiffness": "k h / (gamma R), k = -dF/ds",
                  "gap_ratio": "h / R", "shift_ratio": "s / h"},
        "uncertainty": "Richardson extrapolation over the refinement levels (discretisation only)",
        "gap_ratio": list(GAP_RATIOS), "shift_ratio": list(SHIFT_RATIOS),
        **{k: np.round(np.asarray(v), 10).tolist() for k, v in rows.items()},
        "evolver_seconds": round(seconds, 1),
    }
    Path(args.out).write_text(json.dumps(table, indent=1) + "\n")
    print(f"wrote {args.out}: {len(GAP_RATIOS) * len(SHIFT_RATIOS)} points, {seconds:.0f} s of Evolver")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
