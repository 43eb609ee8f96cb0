"""``capillab check --bench FILE [--connect] [--json]``."""
from __future__ import annotations

from .output import print_json


def cmd_check(args) -> int:
    from .check import check_connect
    from .session import check_bench_file

    sim = None
    if args.sim:
        from capillab.quantities import did_you_mean
        from capillab.simulators.bench import BENCHES, INSTRUMENTS, SimulatedBench

        from .bench import check_bench
        from .errors import ConfigError

        known = {**BENCHES, **INSTRUMENTS}
        if args.sim not in known:
            raise ConfigError(f"--sim: unknown simulated bench or instrument {args.sim!r}"
                              f"{did_you_mean(args.sim, known)}; known: {', '.join(known)}")
        # a bench as 'run --sim' has it (in-process, its own clock); one instrument served alone
        sim = SimulatedBench.start(args.sim, in_process=args.sim in BENCHES)
        bench = check_bench(sim.config)
    else:
        bench = check_bench_file(args.bench)
    try:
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


def add_parser(sub) -> None:
    c = sub.add_parser("check", help="check a bench file; --connect also opens and reads every instrument")
    where = c.add_mutually_exclusive_group(required=True)
    where.add_argument("--bench", help="bench config (TOML)")
    where.add_argument("--sim", metavar="BENCH", help="a simulated bench (see 'capillab sim list')")
    c.add_argument("--connect", action="store_true", help="open, identify and read every instrument "
                                                          "(moves nothing, switches no output on)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_check)
