"""``capillab campaign DESIGN.toml`` (run a designed campaign) and ``capillab campaign analyze
INDEX`` (its linear model and ANOVA; Lambert 2010, sec. 6.2.4, table 6.2). See daq/campaign.py
for the design file and analysis/campaign.py for the model."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from .errors import ConfigError
from .output import print_json


def cmd_campaign(args) -> int:
    if args.design == "analyze":
        for flag, given in (("--sim", args.sim), ("--bench", args.bench), ("--out", args.out),
                            ("--seed", args.seed is not None), ("--plan", args.plan)):
            if given:
                raise ConfigError(f"campaign analyze: {flag} belongs to running a campaign")
        if not args.index:
            raise ConfigError("campaign analyze: give the campaign's index (campaign.json or its folder)")
        return cmd_analyze(args)
    if args.index:
        raise ConfigError(f"campaign: unexpected argument {args.index!r} (campaign DESIGN.toml [options], "
                          "or campaign analyze INDEX)")
    if args.response:
        raise ConfigError("campaign: --response belongs to campaign analyze")
    from .campaign import CampaignOptions, exit_code, load_design, print_row, run_campaign

    design = load_design(args.design)
    if args.out and not args.plan:
        from .disk import check_folder

        check_folder(args.out, "a campaign's runs")
    opts = CampaignOptions(out_dir=args.out, sim=args.sim, bench_file=args.bench, seed=args.seed,
                           operator_name=args.operator, assume_yes=args.yes)
    if args.plan:
        return _print_plan(design, opts, args.json)
    from tqdm.contrib.logging import logging_redirect_tqdm

    with logging_redirect_tqdm():
        index = run_campaign(design, opts, progress=None if args.json or args.quiet else print_row)
    if args.json:
        print_json({"index": str(index.path), **index.data})
    else:
        print(index.path)
        failed = [r for r in index.runs if r["status"] != "completed" or r.get("analysis_error")]
        print(f"campaign {index.data['status']}: {len(index.runs) - len(failed)} of {len(index.runs)} "
              "runs completed", file=sys.stderr)
    return exit_code(index)


def _print_plan(design, opts, as_json: bool) -> int:
    seed = opts.seed if opts.seed is not None else design.seed
    if design.order == "randomized" and seed is None:
        raise ConfigError("--plan of a randomized campaign needs its seed (--seed N or campaign.seed)")
    plan = design.plan(seed)
    rows = [{"run": r["run"], "cell": r["cell"], "repetition": r["repetition"],
             "levels": {f.name: f.texts[r["levels"][f.name]] for f in design.factors}} for r in plan]
    if as_json:
        print_json({"protocol": design.protocol, "seed": seed, "runs": rows})
        return 0
    for r in rows:
        print(f"run {r['run']:>3}  cell {r['cell']:>2}  rep {r['repetition']:>2}  "
              + ", ".join(f"{k}={v}" for k, v in r["levels"].items()))
    return 0


# --- analyze ---------------------------------------------------------------------------------

def read_index(path: str) -> tuple[Path, dict]:
    from .campaign import INDEX_FORMAT, INDEX_NAME

    p = Path(path)
    if p.is_dir():
        p = p / INDEX_NAME
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no campaign index there") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{p}: not a campaign index ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != INDEX_FORMAT:
        raise ConfigError(f"{p}: not a campaign index (format {INDEX_FORMAT!r} expected)")
    return p, data


def _stored_results(path: Path) -> dict | None:
    import h5py

    from . import h5

    try:
        with h5py.File(path, "r") as f:
            if "results" not in f or "json" not in f["results"].attrs:
                return None
            return json.loads(h5.attr_text(f["results"].attrs["json"]))
    except (OSError, ValueError):
        return None


def _scalar(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def collect(index_path: Path, data: dict, response: str | None) -> tuple[str, list[dict], list[dict], str]:
    """(response, rows for the fit, excluded runs with the reason, units) from the index and
    the results stored in its run files."""
    results = {}
    for r in data["runs"]:
        if r.get("status") == "completed" and r.get("run_file"):
            results[r["run"]] = _stored_results(index_path.parent / r["run_file"])
    if response is None:
        response = data.get("response")
    if response is None:
        from .batch import HEADLINE

        present = [k for k in HEADLINE if any(_scalar((res or {}).get(k)) for res in results.values())]
        if not present:
            raise ConfigError("campaign analyze: no run has a headline result; give --response KEY")
        response = present[0]
    rows, excluded, units = [], [], ""
    for r in data["runs"]:
        res = results.get(r["run"])
        if r.get("status") != "completed":
            excluded.append({"run": r["run"], "reason": f"{r.get('status')}: {r.get('reason', '')}".strip()})
        elif res is None:
            excluded.append({"run": r["run"], "reason": f"no stored results in {r.get('run_file')}"})
        elif not _scalar(res.get(response)):
            v = res.get(response)
            why = "per-cycle values (give a scalar, e.g. its _mean)" if isinstance(v, list) else \
                "missing" if v is None else f"not a finite number ({v!r})"
            excluded.append({"run": r["run"], "reason": f"{response}: {why}"})
        else:
            rows.append({"run": r["run"], "levels": r["levels"], "y": float(res[response])})
            units = units or (res.get("units") or {}).get(response, "")
    if not rows:
        known = sorted({k for res in results.values() for k, v in (res or {}).items() if _scalar(v)})
        raise ConfigError(f"campaign analyze: no run has a value of {response!r}"
                          + (f" (scalars in the results: {', '.join(known)})" if known else ""))
    return response, rows, excluded, units


def cmd_analyze(args) -> int:
    from capillab.analysis.campaign import fit_campaign

    index_path, data = read_index(args.index)
    response, rows, excluded, units = collect(index_path, data, args.response)
    factors = {name: {"kind": f["kind"], "levels": f["levels"]} for name, f in data["factors"].items()}
    result = fit_campaign(rows, factors, response)
    result.update(index=str(index_path), units=units, excluded=excluded)
    if args.json:
        print_json(result)
        return 0
    print(f"campaign {index_path}: {data.get('protocol')}, {result['n']} runs fitted"
          + (f", {len(excluded)} left out" if excluded else ""))
    for e in excluded:
        print(f"  left out: run {e['run']} ({e['reason']})")
    print(f"model: {result['formula']}  ({result['coding']})")
    for name, s in result["normalised"].items():
        print(f"  {name}: {s['min']:.6g} .. {s['max']:.6g} -> -1 .. +1")
    if result["dropped"]:
        print(f"  one level only, left out: {', '.join(result['dropped'])}")
    u = f" ({units})" if units else ""
    print(f"\n{'term':<28} {'value' + u:>16} {'std error':>12} {'t':>9} {'p':>10}")
    for c in result["coefficients"]:
        print(f"{c['term']:<28} {c['value']:>16.6g} {c['std_error']:>12.4g} {_f(c['t'], '9.3f')} "
              f"{_f(c['p'], '10.3g')}")
    print(f"R^2 {result['r_squared']:.4f}, residual std {result['residual_std']:.4g}{u}, "
          f"{result['df_resid']:.0f} residual df")
    print(f"\nANOVA (type 2)\n{'source':<28} {'df':>4} {'sum sq':>12} {'mean sq':>12} {'F':>10} {'p':>10}")
    for a in result["anova"]:
        print(f"{a['source']:<28} {a['df']:>4.0f} {a['sum_sq']:>12.4g} {a['mean_sq']:>12.4g} "
              f"{_f(a['F'], '10.4g')} {_f(a['p'], '10.3g')}")
    return 0


def _f(v, fmt: str) -> str:
    width = int(fmt.split(".")[0])
    return f"{v:{fmt}}" if v is not None else f"{'':>{width}}"


def add_parser(sub) -> None:
    c = sub.add_parser("campaign", help="run a designed campaign of runs (factors, repetitions), or "
                       "`campaign analyze INDEX`: its linear model and ANOVA",
                       description="capillab campaign DESIGN.toml (--sim | --bench FILE) [--out DIR] "
                       "[--seed N]; capillab campaign analyze INDEX [--response KEY] [--json]")
    c.add_argument("design", metavar="DESIGN.toml|analyze", help="the design file, or `analyze`")
    c.add_argument("index", nargs="?", metavar="INDEX", help="with analyze: campaign.json or its folder")
    c.add_argument("--sim", action="store_true", help="run on the simulated bench")
    c.add_argument("--bench", help="bench config (TOML) for real instruments")
    c.add_argument("--out", help="folder for the run files and the index (default: campaigns/NAME-TIME)")
    c.add_argument("--seed", type=int, help="the order's shuffle (and with --sim, run i's bench seed + i)")
    c.add_argument("--operator", default="")
    c.add_argument("--yes", action="store_true", help="answer operator prompts at once")
    c.add_argument("--plan", action="store_true", help="check the design and print the runs; run nothing")
    c.add_argument("--response", help="with analyze: the result to model (default: the design's, "
                   "or the first headline result)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_campaign)
