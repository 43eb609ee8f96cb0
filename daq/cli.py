"""The ``capillab`` command line.

Exit codes: 0 done, 1 the experiment failed or was aborted (or an instrument is
unreachable), 2 bad usage or configuration.
"""
from __future__ import annotations

import argparse
import logging
import re
import sys
import textwrap

from capillab import __version__

from .errors import ConfigError, unknown_name
from .quantity_text import format_number, format_value, readable

log = logging.getLogger("capillab")


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{self.prog}: {_suggest(self, message)}")


_CHOICE = re.compile(r"argument (\S+): invalid choice: '([^']*)' \(choose from (.*)\)$")
_UNKNOWN = re.compile(r"unrecognized arguments: (.*)$")


def _suggest(parser: argparse.ArgumentParser, message: str) -> str:
    """argparse's message with a did-you-mean: a mistyped sub-command or choice names the
    closest one (``unknown command 'rnu' (did you mean 'run'?)``), a mistyped option the
    closest option of that command."""
    m = _CHOICE.search(message)
    if m:
        arg, choices = m.group(1), re.findall(r"'([^']*)'", m.group(3))
        if arg.startswith("-"):
            return unknown_name("value", m.group(2), choices, key=arg).problems[0]
        return unknown_name("command" if arg.endswith("command") else arg.lower(), m.group(2), choices).problems[0]
    m = _UNKNOWN.search(message)
    if m:
        options = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
        first = m.group(1).split()[0]
        if first.startswith("-"):
            return unknown_name("option", first.split("=")[0], options).problems[0]
    return message


class _RunParser(_Parser):
    """``capillab run``: its help ends with the protocols and what each does (built only when the
    help is asked for, so a run imports no protocol it does not use)."""

    def format_help(self):
        import capillab.protocols as protocols

        lines = ["protocols (capillab protocols NAME lists a protocol's settings):"]
        for name in protocols.PROTOCOLS:
            lines.append(textwrap.fill(protocols.summary(name), width=96, initial_indent=f"  {name:<30} ",
                                       subsequent_indent=" " * 33, break_on_hyphens=False))
        self.epilog = "\n".join(lines)
        return super().format_help()


# --- run -------------------------------------------------------------------------------------

def cmd_run(args) -> int:
    from .session import RunRequest, run_session
    from .settings import parse_set_options

    request = RunRequest(protocol=args.protocol, bench_file=args.bench, sim=args.sim,
                         config_file=args.config, overrides=parse_set_options(args.set),
                         out_dir=args.out, operator_name=args.operator, assume_yes=args.yes,
                         analyze=not args.no_analyze, seed=args.seed, speed=_speed(args))
    from tqdm.contrib.logging import logging_redirect_tqdm

    with logging_redirect_tqdm():         # log lines above the progress bar, never inside it
        outcome = run_session(request)
    return report(args, outcome)


def _speed(args) -> float | None:
    """The in-process simulated clock's pace from ``--realtime`` / ``--speed`` (None: as fast
    as the computer allows)."""
    speed = args.speed if args.speed is not None else (1.0 if args.realtime else None)
    if speed is not None and (args.bench or not speed > 0):
        raise UsageError("capillab run: --realtime/--speed pace the simulated bench: they go with --sim"
                         if args.bench else f"capillab run: --speed must be positive, got {speed:g}")
    return speed


def report(args, outcome) -> int:
    if args.json:
        from .output import print_json

        out = {"run_file": str(outcome.run_file), "status": outcome.status}
        if outcome.reason:
            out["reason"] = outcome.reason
        if outcome.analysis is not None:
            out["analysis"] = outcome.analysis
        if outcome.analysis_error:
            out["analysis_error"] = outcome.analysis_error
        print_json(out)
    else:
        if outcome.reason:        # the root cause first, in one line
            print(f"capillab: run {outcome.status}: {readable(outcome.reason)}", file=sys.stderr)
        print(outcome.run_file)
        if outcome.analysis is not None:
            print(outcome.protocol_cls.summary(outcome.analysis))
        if outcome.analysis_error:
            print(f"analysis failed: {outcome.analysis_error}", file=sys.stderr)
    return outcome.exit_code


def cmd_protocols(args) -> int:
    import capillab.protocols as protocols

    names = [args.name] if args.name else list(protocols.PROTOCOLS)
    for name in names:
        try:
            cls = protocols.load(name)
        except KeyError:
            raise unknown_name("protocol", name, protocols.PROTOCOLS) from None
        print(f"{name}  (simulated bench: {cls.BENCH})")
        text = protocols.summary(name, cls)
        if text:
            print(textwrap.fill(text, width=96, initial_indent="    ", subsequent_indent="    ",
                                break_on_hyphens=False))
        print(textwrap.fill(_REANALYSIS, width=96, initial_indent="    ", subsequent_indent="      "))
        for key, spec in cls.SETTINGS.items():
            print(f"  {_mark(cls, key)} {key:<20} {_default_text(spec):<22} {readable(spec.help)}")
            if spec.describe_bound():
                print(textwrap.fill(f"bound: {readable(spec.describe_bound())}", width=96,
                                    initial_indent=" " * 48, subsequent_indent=" " * 50))
        print()
    return 0


#: the legend of ``capillab protocols``' marks (Protocol.ANALYSIS_SETTINGS, RECORD_SETTINGS)
_REANALYSIS = ("A: an analysis setting, `capillab analyze RUN --set` may change it; R: read by the "
               "analysis as recorded; unmarked: acquisition, fixed by the run")


def _mark(cls, key: str) -> str:
    return "A" if key in cls.ANALYSIS_SETTINGS else "R" if key in cls.RECORD_SETTINGS else " "


def _default_text(spec) -> str:
    """A setting's default as people read it (``200 um/s``, ``500 ms``), or where it comes from."""
    if spec.default is None:
        return "(from the bench)"
    if isinstance(spec.default, (bool, str, int)) or not spec.unit:
        return format_number(spec.default) if isinstance(spec.default, float) else str(spec.default)
    return format_value(spec.default, spec.unit)


# --- parser ------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="capillab", description="capillary-force experiments, run files and models")
    p.add_argument("--version", action="version", version=f"capillab {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="log what the bench is doing")
    p.add_argument("-q", "--quiet", action="store_true", help="only warnings on stderr")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)

    from capillab.protocols import PROTOCOLS

    r = sub.add_parser("run", help="run a protocol", formatter_class=argparse.RawDescriptionHelpFormatter,
                       description=textwrap.fill("Run a protocol on a real bench (--bench FILE) or the simulated "
                                                 "one (--sim), record it to an HDF5 run file and analyse it.",
                                                 width=78))
    r.__class__ = _RunParser
    r.add_argument("protocol", metavar="PROTOCOL", help=f"the protocol to run ({len(PROTOCOLS)}, listed below)")
    r.add_argument("--sim", action="store_true", help="run on the simulated bench")
    r.add_argument("--bench", help="bench config (TOML) for real instruments")
    r.add_argument("--config", help="protocol settings (TOML)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="one protocol setting, repeatable; a number with its unit, bare numbers SI "
                        "(--set cycles=1 --set retract_speed=20um/s --set dwell=2s); wins over --config "
                        "and the bench file's [protocol]; 'capillab protocols NAME' lists the keys, units "
                        "and ranges")
    r.add_argument("--out", default="runs", help="folder for run files (default: runs)")
    r.add_argument("--operator", default="", metavar="NAME",
                   help="who runs the bench (free text, e.g. --operator \"A. Smith\"), recorded in the run "
                        "file; default: none")
    r.add_argument("--yes", action="store_true", help="answer operator prompts at once")
    r.add_argument("--no-analyze", action="store_true", help="skip the analysis after the run")
    r.add_argument("--seed", type=int, help="with --sim: draw the bench's imperfect parts from this seed")
    r.add_argument("--realtime", action="store_true",
                   help="with --sim: run the simulated bench at the wall clock's pace (default: as fast "
                        "as the computer allows, on simulated time)")
    r.add_argument("--speed", type=float, metavar="X",
                   help="with --sim: simulated seconds per wall second (e.g. 10); implies pacing")
    r.add_argument("--json", action="store_true",
                   help="print run_file, status and analysis (SI values) as one JSON object")
    r.set_defaults(func=cmd_run)

    pr = sub.add_parser("protocols", help="the protocols and their settings")
    pr.add_argument("name", nargs="?")
    pr.set_defaults(func=cmd_protocols)

    from . import analyst_cli, check_cli, gui_cli, image_cli, model_cli, runfile_cli, sim_cli

    check_cli.add_parser(sub)
    analyst_cli.add_parsers(sub)
    runfile_cli.add_parsers(sub)
    sim_cli.add_parsers(sub, _Parser)

    model_cli.add_parser(sub)
    image_cli.add_parser(sub)
    gui_cli.add_parser(sub)
    from . import campaign_cli

    campaign_cli.add_parser(sub)
    from . import catalog_cli

    catalog_cli.add_parser(sub)
    return p


def _negative_values(argv: list[str]) -> list[str]:
    """``--volume -1nL`` as ``--volume=-1nL``: argparse takes a value that starts with a minus
    and is not a bare number for an option, and says "expected one argument"; joined, the
    value reaches its own check, which says what was expected."""
    out: list[str] = []
    for token in argv:
        if (out and re.match(r"^-\.?\d", token) and out[-1].startswith("--") and "=" not in out[-1]):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def _leaf_parser(parser: argparse.ArgumentParser, args) -> argparse.ArgumentParser:
    """The (sub-)parser of the command given, so an unknown option is matched against that
    command's options."""
    while True:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        chosen = vars(args).get(subs[0].dest) if subs else None
        if chosen not in (subs[0].choices if subs else {}):
            return parser
        parser = subs[0].choices[chosen]


def main(argv=None) -> int:
    if (sys.argv[1:] if argv is None else list(argv)) == ["--version"]:
        print(f"capillab {__version__}")        # before the sub-commands' modules load
        raise SystemExit(0)                     # as argparse's version action does
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(_negative_values(sys.argv[1:] if argv is None else list(argv)))
        if extra:
            _leaf_parser(parser, args).error(f"unrecognized arguments: {' '.join(extra)}")
        level = logging.WARNING if args.quiet else (logging.DEBUG if args.verbose else logging.INFO)
        logging.basicConfig(level=level, format="capillab: %(message)s", stream=sys.stderr)
        if not args.command:
            parser.print_help()
            return 2
        return args.func(args)
    except ConfigError as exc:
        for line in map(readable, exc.problems):
            print(line if line.startswith("capillab") else f"capillab: {line}", file=sys.stderr)
        return 2
    except UsageError as exc:
        print(f"capillab: {exc}" if not str(exc).startswith("capillab") else str(exc), file=sys.stderr)
        return 2
    except ValueError as exc:   # model domain errors and similar user mistakes
        print(f"capillab: {readable(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:          # the reader of our output went away (| head); before
        return 0                     # ConnectionError, of which it is a subclass
    except ConnectionError as exc:   # a dask scheduler (or other service) that does not answer
        print(f"capillab: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("capillab: interrupted", file=sys.stderr)
        return 1
    except Exception as exc:         # noqa: BLE001 - anything else: one line, the traceback on -v
        return _unexpected(exc, argv)


def _unexpected(exc: Exception, argv) -> int:
    """An error no check foresaw: one line, root cause first (the innermost exception of the
    chain), the traceback only with ``-v``; exit 1."""
    root: BaseException = exc
    while True:
        inner = root.__cause__ or (None if root.__suppress_context__ else root.__context__)
        if inner is None:
            break
        root = inner
    text = (str(root).strip().splitlines() or [""])[0]
    print(f"capillab: {type(root).__name__}: {text}" + (f" (then {type(exc).__name__})" if root is not exc else "")
          + " (-v shows the traceback)", file=sys.stderr)
    if "-v" in (sys.argv[1:] if argv is None else list(argv)) or "--verbose" in (sys.argv if argv is None else argv):
        log.exception("traceback")
    return 1


if __name__ == "__main__":
    sys.exit(main())
