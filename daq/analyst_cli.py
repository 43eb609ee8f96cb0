"""``capillab report`` and ``capillab export``: figures, pages and tables from run files."""
from __future__ import annotations

import sys

from .errors import ConfigError


def cmd_report(args) -> int:
    from .disk import check_folder
    from .report import write_report

    check_folder(args.out, "reports")
    code = 0
    for path in args.runs:
        try:
            print(write_report(path, args.out, args.format))
        except ConfigError as exc:
            print(f"capillab: {exc}", file=sys.stderr)
            code = 2
    return code


def cmd_export(args) -> int:
    from capillab.analysis.tables import export

    from .disk import check_folder
    from .runfile_cli import _open_run

    check_folder(args.out, "exported tables")
    code = 0
    for path in args.runs:
        try:
            run = _open_run(path)
        except ConfigError as exc:
            print(f"capillab: {exc}", file=sys.stderr)
            code = 2
            continue
        try:
            for p in export(run, args.out, args.format):
                print(p)
        except ImportError as exc:
            raise ConfigError(f"--format {args.format}: needs {exc.name} (pip install {exc.name})") from None
    return code


def add_parsers(sub) -> None:
    r = sub.add_parser("report", help="an HTML (or PDF) report per run: figures, results, settings, events")
    r.add_argument("runs", nargs="+", metavar="RUN")
    r.add_argument("--out", default="reports", help="folder for the reports (default: reports)")
    r.add_argument("--format", choices=["html", "pdf"], default="html")
    r.set_defaults(func=cmd_report)
    e = sub.add_parser("export", help="streams and results as CSV, netCDF or Parquet tables")
    e.add_argument("runs", nargs="+", metavar="RUN")
    e.add_argument("--format", choices=["csv", "netcdf", "parquet", "tidy-csv"], default="csv",
                   help="tidy-csv: one file, a metadata header and one row per sample, event, result")
    e.add_argument("--out", default="export", help="folder for the tables (default: export)")
    e.set_defaults(func=cmd_export)
