"""``capillab analyze``, ``info``, ``runs`` and ``recover``: the analyst's commands on run files."""
from __future__ import annotations

import logging
import sys
import unicodedata
from pathlib import Path
from typing import TypeGuard

from .errors import ConfigError
from .output import print_json
from .quantity_text import format_number, format_value, readable

log = logging.getLogger("capillab")


def printable(text) -> str:
    """``text`` safe for a terminal: control and format characters (ANSI escapes, newlines,
    carriage returns, bidirectional overrides) shown as Python-style escapes, so a string read
    from a file cannot forge or recolour lines."""
    out = []
    for ch in str(text):
        if ch == "\\":
            out.append("\\\\")
        elif unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp", "Cs", "Co", "Cn"):
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x100 else
                       f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
        else:
            out.append(ch)
    return "".join(out)


def _open_run(path):
    from capillab.analysis.runfile import RunFileError, read_run

    try:
        return read_run(path)
    except RunFileError as exc:
        raise ConfigError(printable(exc)) from None


def _pairs(items, what):
    from .settings import parse_set_options

    try:
        return parse_set_options(items)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("--set", what)) from None


def cmd_analyze(args) -> int:
    """Reanalyse one file (summary or JSON) or many (a table, JSON or CSV)."""
    from .batch import analyse_many, headline, run_files

    paths = run_files(args.runs)
    settings, sample = _pairs(args.set, "--set"), _pairs(args.sample, "--sample")
    if args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {args.jobs}")
    stored = None
    if args.version is not None:
        if len(paths) != 1 or settings or sample:
            raise ConfigError("--version N: one run file, without --set or --sample (the version's "
                              "own parameters are used)")
        stored = _stored_version(paths[0], args.version)
        params = stored.get("parameters") or {}
        settings, sample = dict(params.get("settings") or {}), dict(params.get("sample") or {})
        settings = _analysis_part(paths[0], settings, args.version)
    if len(paths) == 1 and args.jobs == 1 and not args.scheduler and not args.csv:
        return _analyze_one(args, paths[0], settings, sample, stored)
    rows = analyse_many(paths, settings, sample, args.write, args.jobs, args.scheduler,
                        progress=sys.stderr.isatty())
    table = [headline(r) for r in rows]
    if args.json:
        print_json(table)
    elif args.csv:
        _print_csv(table)
    else:
        for r in table:
            state = "ok" if r["ok"] else f"FAILED: {r['error']}"
            values = ", ".join(with_units(v, r["units"].get(k, ""), k) for k, v in r.items()
                               if k not in ("file", "protocol", "status", "ok", "error", "units")
                               and v is not None)
            print(printable(f"{r['file']:<40} {r['protocol']:<16} {r['status']:<10} {values or state}"))
    return 0 if all(r["ok"] for r in table) else 1


def _analyze_one(args, path, settings: dict, sample: dict, stored: dict | None) -> int:
    """One run file reanalysed: its summary or JSON on stdout, what happened on stderr;
    with ``stored`` (``--version N``) the result compared with that version's."""
    from .batch import analyse_path

    row = analyse_path(str(path), settings, sample, args.write)
    if row.get("config_error"):
        raise ConfigError(*row["error"].split("; "))
    if row.get("file_error"):
        raise ConfigError(printable(row["error"]))
    if not row["ok"]:
        print(printable(f"{path}: cannot analyse ({row['error']}); status {row['status']}"),
              file=sys.stderr)
        return 1
    result = row["result"]
    if result.get("unfinished"):
        print(printable(f"{path}: unfinished run (status {row['status']!r}: the process stopped "
                        "before closing the file); analysed the data up to its last flush"),
              file=sys.stderr)
    if row.get("version"):
        print(f"{path}: analysis version {row['version']} written", file=sys.stderr)
    differs = _compare_version(path, result, stored, args.version) if stored is not None else []
    if args.json:
        print_json(result)
    else:
        import capillab.protocols as protocols

        print(protocols.load(row["protocol"]).summary(result))
        for flag in result.get("instrument_flags") or []:   # figures not from the run's own record
            print(printable(f"flag: {flag}"))
        if result.get("unfinished"):
            print("unfinished run: only the cycles completed before the file was left are shown")
        for key, (old, new) in (row.get("changed") or {}).items():
            print(f"changed: {key} {old!r} -> {new!r}")
    if differs:
        return 1
    return 0 if row["status"] in ("completed", "running", "crashed") else 1


def _compare_version(path, result: dict, stored: dict, version) -> list[str]:
    """The keys in which ``result`` differs from a stored analysis version (said on stderr)."""
    from .output import clean

    differs = differences(clean(result), stored["results"])
    if differs:
        print(printable(f"{path}: does not reproduce analysis version {version}: "
                        + ", ".join(differs[:8]) + (" ..." if len(differs) > 8 else "")),
              file=sys.stderr)
    else:
        print(f"{path}: reproduces analysis version {version}", file=sys.stderr)
    return differs


def _print_csv(table: list[dict]) -> None:
    """The headline table as CSV on stdout, each quantity's unit in its column's name."""
    import csv

    fixed = ("file", "protocol", "status", "ok", "error")
    units = {}
    for r in table:
        units.update({k: u for k, u in r["units"].items() if u})
    keys = list(dict.fromkeys(k for r in table for k in r if k != "units"))
    label = {k: f"{k} ({units[k]})" if units.get(k) and k not in fixed else k for k in keys}
    w = csv.DictWriter(sys.stdout, fieldnames=[label[k] for k in keys])
    w.writeheader()
    w.writerows({label[k]: v for k, v in r.items() if k != "units"} for r in table)


def with_units(value: float, unit: str, key: str = "") -> str:
    """``key value unit`` for a table, as ``quantity_text.format_value`` writes it
    (``pull_off_force_mean 296.5 uN``; a count as it is)."""
    if isinstance(value, (bool, int, str)) or not unit or unit == "1":
        text = format_number(value) if isinstance(value, float) else str(value)
    else:
        text = format_value(value, unit)
    return f"{key} {text}" if key else text


def _analysis_part(path, settings: dict, number: int) -> dict:
    """Version ``number``'s settings that its protocol's analysis takes. A version written
    before the analysis settings were declared may carry an acquisition setting (``cycles``)
    that no analysis read, so its results are the recorded value's: it is replayed without
    it, and stderr says so."""
    import capillab.protocols as protocols

    if not settings:
        return settings
    try:
        cls = protocols.load(_open_run(path).protocol)
    except KeyError:            # no such protocol: the reanalysis's row says so
        return settings
    kept = {k: v for k, v in settings.items() if k in cls.ANALYSIS_SETTINGS or k not in cls.SETTINGS}
    for key in settings.keys() - kept.keys():
        print(printable(f"{path}: analysis version {number}'s settings.{key} is an acquisition setting, "
                        "which its analysis never took: replayed without it"), file=sys.stderr)
    return kept


def _stored_version(path, number: int) -> dict:
    from capillab.analysis.versions import read_version

    try:
        return read_version(path, number)
    except KeyError as exc:
        raise ConfigError(printable(exc.args[0])) from None
    except OSError as exc:
        raise ConfigError(printable(f"{path}: cannot read its analysis versions ({exc})")) from None


def differences(new, old, rel: float = 1e-9, prefix: str = "") -> list[str]:
    """The keys where two result objects differ (numbers to ``rel``; NaN equals NaN/null)."""
    import math

    def num(x) -> TypeGuard[int | float]:
        return isinstance(x, (int, float)) and not isinstance(x, bool)

    if isinstance(new, dict) and isinstance(old, dict):
        out = []
        for k in dict.fromkeys([*old, *new]):
            if k not in new or k not in old:
                out.append(f"{prefix}{k}")
            else:
                out += differences(new[k], old[k], rel, f"{prefix}{k}.")
        return out
    key = prefix.rstrip(".") or "(result)"
    if isinstance(new, list) and isinstance(old, list):
        if len(new) != len(old):
            return [key]
        return [key] if any(differences(a, b, rel, "x.") for a, b in zip(new, old)) else []
    def none_like(x) -> bool:
        return x is None or (isinstance(x, float) and math.isnan(x))

    if none_like(new) and none_like(old):
        return []
    if num(new) and num(old):
        return [] if math.isclose(new, old, rel_tol=rel, abs_tol=0.0) else [key]
    return [] if new == old else [key]


def _versions(run) -> list[dict]:
    from capillab.analysis.versions import list_versions

    if run.opened == "swmr":
        return []
    try:
        return list_versions(run.path)
    except OSError:
        return []


def cmd_info(args) -> int:
    run = _open_run(args.file)
    info = {
        "file": str(run.path), "protocol": run.protocol, "status": run.status,
        "reason": run.attrs.get("reason", ""), "start_time": run.attrs.get("start_time"),
        "end_time": run.attrs.get("end_time"), "format_version": run.attrs.get("format_version"),
        "capillab_version": run.attrs.get("capillab_version"), "operator": run.attrs.get("operator", ""),
        "streams": {n: {"samples": len(s.time), "units": s.units} for n, s in run.streams.items()},
        "events": len(run.events), "has_results": run.results is not None,
    }
    info["opened"] = run.opened
    info["analyses"] = _versions(run)
    if run.opened == "swmr":
        info["note"] = ("unfinished: the writer never closed the file (still running or crashed; "
                        "read through SWMR, `capillab recover` makes a clean copy)")
    elif run.status == "crashed":
        info["note"] = "recovered copy of a run whose process died"
    elif run.status == "running":
        info["note"] = "unfinished: the run never closed its file (crashed while closing it)"
    info["uid"] = run.uid
    software = run.meta("software")
    if isinstance(software, dict):
        info["software"] = software
    if args.version is not None:
        shown = next((v for v in info["analyses"] if v["version"] == args.version), None)
        if shown is None:
            have = ", ".join(str(v["version"]) for v in info["analyses"]) or "none"
            raise ConfigError(printable(f"{run.path}: no analysis version {args.version} (versions: {have})"))
        if args.json:
            print_json(shown)
            return 0
        import capillab.protocols as protocols

        print(f"{'analysis':>16}: v{shown['version']:03d} {printable(shown['created'])}")
        code = shown.get("software") or {"capillab": shown.get("capillab_version")}
        print(f"{'software':>16}: {printable(_software_line(code))}")
        changed = ", ".join(f"{k} {a!r} -> {b!r}" for k, (a, b) in shown["changed"].items()) or "as recorded"
        print(f"{'parameters':>16}: {printable(changed)}")
        if shown.get("origin"):
            print(f"{'origin':>16}: {printable(shown['origin'])}")
        try:
            print(protocols.load(run.protocol).summary(shown["results"]))
        except KeyError:
            print_json(shown["results"])
        return 0
    if run.results is not None:
        from .report import budget_sections

        info["budgets"] = [{"result": t, "components": rows, "advice": a}
                           for t, rows, a in budget_sections(run.results)]
    if args.json:
        print_json(info)
        return 0
    for key in ("file", "uid", "protocol", "status", "reason", "start_time", "end_time", "operator",
                "format_version", "capillab_version"):
        if info.get(key):
            print(f"{key:>16}: {printable(readable(str(info[key])))}")
    if "software" in info:
        print(f"{'software':>16}: {printable(_software_line(info['software']))}")
    if "note" in info:
        print(f"{'note':>16}: {info['note']}")
    for name, s in info["streams"].items():
        print(f"{'stream':>16}: {printable(name)} ({s['samples']} samples, {printable(s['units'])})")
    kinds = {}
    for e in run.events:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    print(f"{'events':>16}: " + ", ".join(f"{printable(k)} x{v}" for k, v in kinds.items()))
    for v in info["analyses"]:
        changed = ", ".join(f"{k} {a!r} -> {b!r}" for k, (a, b) in v["changed"].items()) or "as recorded"
        print(f"{'analysis':>16}: v{v['version']:03d} {printable(v['created'])} ({printable(changed)})")
    _print_budgets(info.get("budgets", []))
    return 0


def _print_budgets(budgets: list[dict]) -> None:
    """Each headline result's uncertainty budget, largest component first (GUM components)."""
    if not budgets:
        return
    print(f"{'budgets':>16}: {len(budgets)} results (component, type, contribution, % of the variance, source)")
    for b in budgets:
        print(f"  {printable(b['result'])}")
        for name, kind, _v, _s, _sens, contribution, percent, source in b["components"]:
            print(f"    {printable(name)[:60]:60s} {kind}  {contribution:>14s} {percent:>6s} %  {printable(source)}")
        if b["advice"]:
            print(f"    -> {printable(b['advice'])}")


def _software_line(code: dict) -> str:
    text = f"capillab {code.get('capillab', '?')}"
    if code.get("git_commit"):
        text += f" (git {code['git_commit'][:12]}{', modified' if code.get('git_dirty') else ''})"
    packages = code.get("packages") or {}
    if packages:
        text += "; " + ", ".join(f"{k} {v}" for k, v in packages.items())
    return text


def cmd_runs(args) -> int:
    """Every ``*.h5`` of the folder: good run files with protocol, status, start and duration;
    the others marked ``BAD`` with the reason (listed, never skipped silently)."""
    from capillab.analysis.runfile import RunFileError, read_run

    folder = Path(args.dir)
    if not folder.is_dir():
        raise ConfigError(printable(f"{folder}: a file, not a folder ('capillab info FILE' reads one run file)"
                                    if Path(folder).is_file() else f"{folder}: no such folder"))
    rows = []
    for p in sorted(folder.glob("*.h5")):
        try:
            run = read_run(p, attrs_only=True)
        except RunFileError as exc:
            rows.append({"file": p.name, "ok": False, "error": str(exc)})
            continue
        duration = run.attrs.get("duration")
        rows.append({"file": p.name, "ok": True, "protocol": run.protocol, "status": run.status,
                     "start_time": run.attrs.get("start_time", ""),
                     "duration": float(duration) if isinstance(duration, (int, float)) else None,
                     "unfinished": run.unfinished})
        if args.results:
            rows[-1].update(_headline_results(p))
    if args.json:
        print_json(rows)
        return 0
    if args.csv:
        import csv

        units = {}
        for r in rows:
            units.update({k: u for k, u in (r.get("units") or {}).items() if u})
        keys = list(dict.fromkeys(k for r in rows for k in r if k != "units"))
        label = {k: f"{k} ({units[k]})" if units.get(k) else k for k in keys}
        w = csv.DictWriter(sys.stdout, fieldnames=[label[k] for k in keys])
        w.writeheader()
        w.writerows({label[k]: v for k, v in r.items() if k != "units"} for r in rows)
        return 0
    for r in rows:
        name = printable(r["file"])
        if not r["ok"]:
            print(f"{name:<40} BAD          {printable(r['error'])}")
            continue
        dur = f"{r['duration']:.1f} s" if r["duration"] is not None else "-"
        status = r["status"] + ("*" if r["unfinished"] and r["status"] != "crashed" else "")
        extra = "".join(f"  {with_units(v, (r.get('units') or {}).get(k, ''), k)}" for k, v in r.items()
                        if k not in ("file", "ok", "protocol", "status", "start_time", "duration",
                                     "unfinished", "units"))
        print(f"{name:<40} {printable(r['protocol']):<12} {printable(status):<10} "
              f"{printable(r['start_time']):<30} {dur}{extra}")
    if any(r["ok"] and r["unfinished"] for r in rows):
        print("* unfinished: the writer never closed the file (running or crashed; see recover)")
    return 0


def _headline_results(path) -> dict:
    """The stored results' headline values (no reanalysis: runs lists, analyze recomputes)."""
    import h5py

    from . import h5
    from .batch import HEADLINE

    try:
        with h5py.File(path, "r") as f:
            if "results" not in f or "json" not in f["results"].attrs:
                return {}
            import json

            results = json.loads(h5.attr_text(f["results"].attrs["json"]))
    except (OSError, ValueError):
        return {}
    out = {k: results[k] for k in HEADLINE if isinstance(results.get(k), (int, float))
           and not isinstance(results.get(k), bool)}
    units = results.get("units") if isinstance(results.get("units"), dict) else {}
    if out:
        out["units"] = {k: str(units.get(k, "")) for k in out}
    return out


def cmd_recover(args) -> int:
    from capillab.analysis.runfile import RunFileError

    from .recorder import recover

    src = Path(args.file)
    try:
        dst = recover(src, args.out)
    except FileExistsError:
        raise ConfigError(printable(f"{args.out or src.stem + '-recovered.h5'} exists; give --out")) from None
    except RunFileError as exc:
        raise ConfigError(printable(exc)) from None
    except OSError as exc:
        print(printable(f"{src}: cannot recover ({exc})"), file=sys.stderr)
        return 1
    print(printable(dst))
    return 0


def add_parsers(sub) -> None:
    a = sub.add_parser("analyze", help="(re)analyse run files with new parameters")
    a.add_argument("runs", nargs="+", metavar="RUN", help="run files or folders of run files")
    a.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="an analysis setting of the run's protocol (detection thresholds, fit options, "
                        "calibration constants: 'capillab protocols NAME' marks them A); an acquisition "
                        "setting is refused")
    a.add_argument("--sample", action="append", default=[], metavar="KEY=VALUE",
                   help="a [sample] value (contact angle, volume, liquid)")
    a.add_argument("--write", action="store_true", help="append the analysis as a new version")
    a.add_argument("--version", type=int, metavar="N",
                   help="reanalyse with analysis version N's parameters and compare with it "
                        "(0: the analysis made during the run)")
    a.add_argument("--jobs", type=int, default=1, help="worker processes (dask.distributed)")
    a.add_argument("--scheduler", help="address of a running dask scheduler (tcp://HOST:8786)")
    a.add_argument("--csv", action="store_true", help="the table of results as CSV")
    a.add_argument("--json", action="store_true")
    a.set_defaults(func=cmd_analyze)

    i = sub.add_parser("info", help="describe a run file")
    i.add_argument("file")
    i.add_argument("--version", type=int, metavar="N", help="show analysis version N as stored")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=cmd_info)

    rl = sub.add_parser("runs", help="list the run files of a folder")
    rl.add_argument("dir", nargs="?", default="runs")
    rl.add_argument("--results", action="store_true", help="add the headline results as columns")
    rl.add_argument("--csv", action="store_true", help="the list as CSV")
    rl.add_argument("--json", action="store_true")
    rl.set_defaults(func=cmd_runs)

    rc = sub.add_parser("recover", help="write a clean copy of a run file whose process died")
    rc.add_argument("file")
    rc.add_argument("--out")
    rc.set_defaults(func=cmd_recover)
