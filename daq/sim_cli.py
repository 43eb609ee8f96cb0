"""``capillab sim list`` and ``capillab sim serve``."""
from __future__ import annotations

import sys

from .errors import ConfigError, unknown_name

#: the last line of the bench file ``sim serve`` prints: a reader has the whole file once it sees it
END_OF_BENCH_FILE = "# end of bench file\n"


def _fault_table(args, single: bool) -> dict:
    """``--fault`` options (and ``--faults FILE``'s ``[faults]`` table) -> the bench's table."""
    from capillab.simulators.faults import parse_bench_fault, parse_fault

    table: dict[str, list] = {}
    if args.faults_file:
        import tomllib

        try:
            with open(args.faults_file, "rb") as f:
                doc = tomllib.load(f)
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"--faults {args.faults_file}: {exc}") from None
        faults = doc.get("faults", {})
        if not isinstance(faults, dict):
            raise ConfigError(f"--faults {args.faults_file}: [faults] must be a table")
        for name, value in faults.items():
            table.setdefault(name, []).extend(value if isinstance(value, list) else [value])
    for text in args.fault or []:
        if single:
            spec = text[len(args.name) + 1:] if text.startswith(args.name + ":") else text
            table.setdefault(args.name, []).append(parse_fault(spec))
        else:
            name, spec = parse_bench_fault(text)
            table.setdefault(name, []).append(spec)
    return table


def cmd_sim(args) -> int:
    from capillab.simulators.registry import REGISTRY, open_bench
    from capillab.simulators.server import is_loopback, parse_listen

    if args.sim_command == "list":
        for name, spec in REGISTRY.items():
            print(f"{name:<18} {spec.description}")
        return 0
    import signal
    import threading

    if args.name not in REGISTRY:
        raise unknown_name("bench or instrument", args.name, list(REGISTRY), "capillab sim list")
    single = REGISTRY[args.name].single
    if args.listen and not single:
        raise ConfigError("--listen serves one instrument; a bench picks its own ports")
    try:
        if args.listen:
            where = parse_listen(args.listen)
            if where != "pty" and not is_loopback(where[0]):
                print(f"warning: {args.name} is served on {where[0]}, not a loopback address: anyone who "
                      "can reach this host can drive the simulated instrument", file=sys.stderr)
        faults = _fault_table(args, single=single)
        # served on ptys and TCP on the wall clock, a bench as much as an instrument
        bench = open_bench(args.name, listen=args.listen, faults=faults or None, in_process=False)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    except OSError as exc:
        print(f"cannot serve {args.name}: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *a: stop.set())
    for name, inj in bench.faults.items():
        print(f"faults armed on {name}: {inj.describe()}", file=sys.stderr, flush=True)
    print(bench.toml + END_OF_BENCH_FILE, flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        bench.stop()
        for name, e in bench.fault_events():
            print(f"fault fired on {name}: {e.spec} at {e.elapsed:.3f} s ({e.request!r})", file=sys.stderr)
    return 0


def add_parsers(sub, parser_class) -> None:
    s = sub.add_parser("sim", help="simulated benches and instruments")
    ss = s.add_subparsers(dest="sim_command", parser_class=parser_class, required=True)
    ss.add_parser("list", help="list the simulated benches and instruments")
    serve = ss.add_parser("serve", help="serve a bench or one instrument until SIGINT/SIGTERM",
                          description="Serve a simulated bench or one simulated instrument on the wall clock "
                                      "(ptys and TCP on 127.0.0.1) until SIGINT/SIGTERM, and print the bench file "
                                      "that reaches it on stdout. The file is complete when its last line, "
                                      f"'{END_OF_BENCH_FILE.strip()}', has been printed; 'capillab check --bench FILE' "
                                      "and 'capillab run PROTOCOL --bench FILE' take it as it is.")
    serve.add_argument("name")
    serve.add_argument("--listen", help="tcp://HOST:PORT (explicit host) or pty, for a single instrument")
    serve.add_argument("--fault", action="append", metavar="[INSTRUMENT:]KIND[@TRIGGER]",
                       help="inject a fault (repeatable); a bench needs INSTRUMENT:, e.g. "
                            "stage:close@after=20:POS\\?; kinds: drop, garble, delay, close, stall, nan, "
                            "out-of-range, slow (see simulators/faults.py)")
    serve.add_argument("--faults", dest="faults_file", metavar="FILE",
                       help="a TOML file whose [faults] table maps instrument -> spec or list of specs")
    s.set_defaults(func=cmd_sim)
