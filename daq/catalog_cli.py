"""``capillab catalog``: index run files into a catalogue (SQLite beside the runs, or
PostgreSQL by URL) and query it by protocol, status, time, sample keys, settings and results
with units (daq/catalog.py)."""
from __future__ import annotations

import sys

from .errors import ConfigError
from .output import print_json


def _open(args, folder=None, read_only=False):
    from .catalog import Catalog, resolve_url

    return Catalog(resolve_url(args.db, folder), read_only=read_only)


def cmd_index(args) -> int:
    cat = _open(args, args.dirs[0])
    try:
        stats = cat.index(args.dirs, recursive=not args.no_recursive)
    finally:
        cat.close()
    from .runfile_cli import printable

    for line in stats["bad"]:
        print(printable(f"capillab: not indexed: {line}"), file=sys.stderr)
    print(f"{cat.shown_url}: {stats['indexed']} indexed, {stats['unchanged']} unchanged, "
          f"{stats['removed']} gone, {len(stats['bad'])} unreadable")
    return 0


def _where(args) -> str:
    parts = [args.where] if args.where else []
    for key in ("protocol", "status", "operator"):
        if vars(args)[key]:
            parts.append(f"{key} = {vars(args)[key]}")
    if args.since:
        parts.append(f"start_time >= {args.since}")
    if args.until:
        parts.append(f"start_time <= {args.until}")
    for item in args.sample:
        if "=" not in item:
            raise ConfigError(f"--sample {item!r}: KEY=VALUE")
        k, v = item.split("=", 1)
        parts.append(f"sample.{k.strip()} = {v.strip()}")
    return " and ".join(parts)


#: results shown in the table when the query names none: the first two each run has
HEADLINE = ("pull_off_force_mean", "stiffness", "lateral_stiffness", "tau_d", "slope",
            "equilibrium_height", "evaporation.rate")


def cmd_query(args) -> int:
    from .catalog import parse_where

    where = _where(args)
    asked = [key for kind, key, _op, _v in parse_where(where) if kind == "result"]
    cat = _open(args, read_only=True)
    try:
        _known_results(cat, asked)
        # whole records for JSON and CSV, the driver's tuples (an Answer) for the rest
        records = cat.records(where, limit=args.limit) if args.json or args.csv else None
        answer = None if records is not None else _answer(cat, args, where, asked)
    finally:
        cat.close()
    if records is not None:
        if args.json:
            print_json(records)
        else:
            _print_csv(records)
        return 0 if records else 1
    if args.paths:
        _print_paths(answer)
    else:
        _print_table(answer, limit=2 if not asked else None)
    return 0 if answer else 1


def _known_results(cat, asked: list[str]) -> None:
    """A result no run in the catalogue has (a misspelt key, or a run column written wrong:
    ``protocl``) is named, with its near matches, instead of answering no run."""
    if not asked:
        return
    import difflib

    from .catalog import RUN_COLUMNS

    held = cat.result_keys()
    problems = []
    for key in dict.fromkeys(asked):
        if key not in held:
            near = difflib.get_close_matches(key, [*RUN_COLUMNS, *held], n=2)
            problems.append(f"--where {key}: no run in the catalogue has this result"
                            + (f" (did you mean {' or '.join(near)}?)" if near else ""))
    if problems:
        raise ConfigError(*problems)


def _answer(cat, args, where: str, asked: list[str]):
    """The query's Answer: the paths alone, or the table's columns and the results asked for
    (without any, the headline results the catalogue holds)."""
    if args.paths:
        return cat.query(where, limit=args.limit, columns=("path",))
    held = set(cat.result_keys()) if not asked else set()
    shown = tuple(dict.fromkeys(asked)) or tuple(k for k in HEADLINE if k in held)
    return cat.query(where, limit=args.limit, columns=_TABLE + tuple(f"result.{k}" for k in shown))


_TABLE = ("path", "protocol", "status", "start_time")


def _safe(text: str) -> str:
    """``text`` as runfile_cli.printable shows it; plain printable ASCII without a backslash
    (nearly every line) is returned as it is, not examined character by character (that took
    0.5 ms a line: seconds for a 10,000-run answer)."""
    if text.isascii() and text.isprintable() and "\\" not in text:
        return text
    from .runfile_cli import printable

    return printable(text)


def _print_paths(answer) -> None:
    sys.stdout.write("".join(_safe(p) + "\n" for (p,) in answer.rows if p))


def _print_csv(rows: list[dict]) -> None:
    import csv

    units = {}
    for r in rows:
        units.update({k: u for k, u in (r["units"].get("results") or {}).items() if u})
    keys = list(dict.fromkeys(k for r in rows for k in r["results"]))
    cols = ["path", "uid", "protocol", "status", "start_time", "operator"]
    w = csv.writer(sys.stdout)
    w.writerow(cols + [f"{k} ({units[k]})" if units.get(k) else k for k in keys])
    for r in rows:
        w.writerow([(r["paths"] or [""])[0]] + [r[c] for c in cols[1:]]
                   + [r["results"].get(k, "") for k in keys])


def _print_table(answer, limit: int | None) -> None:
    """One line per run: path, protocol, status, start time and its results with units (the
    first ``limit`` it has, when the query named none)."""
    from .runfile_cli import with_units

    keys = [c[len("result."):] for c in answer.columns[len(_TABLE):]]
    units = [answer.units.get(f"result.{k}", "") for k in keys]
    lines = []
    for path, protocol, status, start, *nums in answer.rows:
        shown = [with_units(x, u, k) for k, u, x in zip(keys, units, nums) if x is not None]
        values = ", ".join(shown[:limit])
        lines.append(_safe(f"{path or '(no file)':<50} {protocol:<16} {status:<10} "
                           f"{start:<30} {values}"))
    sys.stdout.write("".join(line + "\n" for line in lines))
    print(f"{len(answer)} run(s)", file=sys.stderr)


def cmd_find(args) -> int:
    from .runfile_cli import printable

    cat = _open(args, read_only=True)
    try:
        paths = cat.paths_of(args.uid)
    finally:
        cat.close()
    for p in paths:
        print(printable(p))
    if not paths:
        print(f"capillab: no file of run {printable(args.uid)} in {cat.shown_url}", file=sys.stderr)
    return 0 if paths else 1


def add_parser(sub) -> None:
    c = sub.add_parser("catalog", help="index run files into a catalogue and query it")
    csub = c.add_subparsers(dest="catalog_command", parser_class=type(c))
    dbhelp = ("the catalogue: a SQLite file or folder, or a URL (postgresql://USER@HOST:PORT/DB; "
              "the password from PGPASSWORD or ~/.pgpass); default $CAPILLAB_CATALOG, else "
              "capillab-catalog.sqlite beside the runs")
    i = csub.add_parser("index", help="index (incrementally) the run files of folders")
    i.add_argument("dirs", nargs="+", metavar="DIR")
    i.add_argument("--db", help=dbhelp)
    i.add_argument("--no-recursive", action="store_true", help="only the folders' own *.h5")
    i.set_defaults(func=cmd_index)
    q = csub.add_parser("query", help="the runs matching conditions (a table, CSV, JSON or paths)")
    q.add_argument("--where", default="", help='e.g. "protocol = pull-off and sample.liquid = water '
                                              'and pull_off_force_mean > 250 uN"')
    q.add_argument("--protocol")
    q.add_argument("--status")
    q.add_argument("--operator")
    q.add_argument("--since", help="start time >= (ISO 8601)")
    q.add_argument("--until", help="start time <= (ISO 8601)")
    q.add_argument("--sample", action="append", default=[], metavar="KEY=VALUE")
    q.add_argument("--limit", type=int)
    q.add_argument("--db", help=dbhelp)
    fmt = q.add_mutually_exclusive_group()
    fmt.add_argument("--csv", action="store_true")
    fmt.add_argument("--json", action="store_true")
    fmt.add_argument("--paths", action="store_true",
                     help="one path per run, for capillab analyze/report/export $(...)")
    q.set_defaults(func=cmd_query)
    f = csub.add_parser("find", help="the files of a run, by its uid (moved or copied files)")
    f.add_argument("uid")
    f.add_argument("--db", help=dbhelp)
    f.set_defaults(func=cmd_find)

    def need_sub(args) -> int:
        c.print_help()
        return 2

    c.set_defaults(func=need_sub)
