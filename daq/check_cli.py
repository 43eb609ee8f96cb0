"""``capillab check --bench FILE [--connect] [--json]``."""
from __future__ import annotations

from .output import print_json


def cmd_check(args) -> int:
    from .bench import check_bench
    from .check import check_connect
    from .session import open_bench

    # a bench as 'run --sim' has it (in-process, its own clock); one instrument served alone
    raw, _text, sim = open_bench(sim=args.sim, bench_file=args.bench)
    try:
        bench = check_bench(raw)
        _check_protocol_keys(bench.protocol, str((raw.get("bench") or {}).get("name", "")))
        if not args.connect:
            out = {"bench": args.bench or f"simulated {args.sim}", "valid": True,
                   "instruments": {n: {"driver": s.name, "capabilities": [c.__name__ for c in s.capabilities]}
                                   for n, s in bench.specs.items()}}
            if args.json:
                print_json(out)
            else:
                print(f"{out['bench']}: valid")
                for n, e in out["instruments"].items():
                    print(f"  {n:<16} {e['driver']:<20} {', '.join(e['capabilities'])}")
            return 0
        report = check_connect(bench, in_process=sim.in_process if sim else None)
    finally:
        if sim is not None:
            sim.stop()
    if args.json:
        print_json(report)
    else:
        for name, e in report["instruments"].items():
            state = "ok" if e["ok"] else "FAILED"
            ident = e["identity"].get("idn") or e["identity"].get("model") or e["identity"].get("kind", "")
            reads = ", ".join(f"{k} {r['value']:.6g} {r['units']}".rstrip() for k, r in e["readings"].items())
            print(f"{name:<16} {e['driver']:<18} {state:<7} {ident}")
            if reads:
                print(f"{'':<16} {reads}")
            for w in e["warnings"]:
                print(f"{'':<16} warning: {w}")
            if e["error"]:
                print(f"{'':<16} error: {e['error']}")
    return 0 if all(e["ok"] for e in report["instruments"].values()) else 1


def _check_protocol_keys(table: dict, bench_name: str = "") -> None:
    """A ``[protocol]`` key is a setting of some protocol: a misspelt one (``approach_limt``)
    is refused here, as ``run`` would refuse it, not passed as valid. ConfigError listing them."""
    if not table:
        return
    import difflib

    import capillab.protocols as protocols

    # protocols loaded one by one until every key is known (loading all 19 takes a second;
    # only a key that no protocol has needs them all)
    seen: set[str] = set()
    # the protocol a served bench is named after first: its table is mostly that protocol's
    for name in sorted(protocols.PROTOCOLS, key=lambda n: (n != bench_name, not bench_name or bench_name not in n)):
        seen |= set(protocols.load(name).SETTINGS)
        if set(table) <= seen:
            return
    known = sorted(seen)
    problems = []
    for key in table:
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1)
            problems.append(f"protocol.{key}: not a setting of any protocol"
                            + (f" (did you mean {near[0]}?)" if near else " ('capillab protocols NAME' lists them)"))
    if problems:
        from .errors import ConfigError

        raise ConfigError(*problems)


def add_parser(sub) -> None:
    c = sub.add_parser("check", help="check a bench file; --connect also opens and reads every instrument")
    where = c.add_mutually_exclusive_group(required=True)
    where.add_argument("--bench", help="bench config (TOML)")
    where.add_argument("--sim", metavar="BENCH", help="a simulated bench (see 'capillab sim list')")
    c.add_argument("--connect", action="store_true", help="open, identify and read every instrument "
                                                          "(moves nothing, switches no output on)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_check)
