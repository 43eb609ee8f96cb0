"""The ``capillab`` command line.

Exit codes: 0 done, 1 the experiment failed or was aborted (or an instrument is
unreachable), 2 bad usage or configuration.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

from capillab import __version__

from .errors import ConfigError

log = logging.getLogger("capillab")


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{self.prog}: {message}")


def _json_default(o):
    try:
        return float(o)
    except (TypeError, ValueError):
        return str(o)


def _clean(obj):
    """NaN/inf are not JSON: they become null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        try:
            return _clean(obj.item())
        except (ValueError, AttributeError):
            pass
    return obj


def print_json(obj) -> None:
    print(json.dumps(_clean(obj), default=_json_default, indent=2))


# --- run -------------------------------------------------------------------------------------

def cmd_run(args) -> int:
    from capillab import protocols

    from .engine import RunContext, run_protocol
    from .instruments import Instruments, validate_bench
    from .recorder import RunRecorder, unique_run_path
    from .settings import load_toml, parse_set_options, resolve_settings

    try:
        proto_cls = protocols.load(args.protocol)
    except KeyError:
        raise ConfigError(f"unknown protocol {args.protocol!r} (known: {', '.join(protocols.PROTOCOLS)})") from None
    overrides = parse_set_options(args.set)
    file_settings = load_toml(args.config, "protocol config") if args.config else {}
    file_settings = file_settings.get("settings", file_settings)
    if not args.sim and not args.bench:
        raise ConfigError("give --bench FILE for real instruments, or --sim for the simulated bench")
    resolve_settings(proto_cls.SETTINGS, file_settings, overrides, complete=False)
    bench = None
    if args.sim:
        from capillab.simulators.bench import SimulatedBench

        log.info("starting the simulated %s bench", proto_cls.BENCH)
        bench = SimulatedBench.start(proto_cls.BENCH)
        bench_config = bench.config
        bench_text = bench.toml
    else:
        bench_config = load_toml(args.bench, "bench config")
        bench_text = Path(args.bench).read_text()
    try:
        validate_bench(bench_config)
        settings = resolve_settings(proto_cls.SETTINGS, bench_config.get("protocol", {}),
                                    file_settings, overrides)
        protocol = proto_cls(settings)
        sample = dict(bench_config.get("sample", {}))
        from .interlocks import Interlocks

        interlocks = Interlocks()
        interlocks.add_from_config(bench_config.get("interlocks", {}), protocol.streams())
        path = unique_run_path(args.out, proto_cls.NAME)
        metadata = {
            "operator": args.operator, "sample": sample, "settings": settings,
            "protocol_config": json.dumps(settings, default=float), "bench_config": bench_text,
            "simulated": bool(args.sim),
        }
        if sample.get("liquid"):
            from capillab.analysis.liquids import liquid

            try:
                metadata["liquid"] = liquid(sample["liquid"]).as_dict()
            except ValueError as exc:
                raise ConfigError(f"bench config [sample]: {exc}") from None
        images = protocol.images(bench_config) if hasattr(protocol, "images") else None
        recorder = RunRecorder(path, proto_cls.NAME, metadata, protocol.streams(), images=images)
        instruments = Instruments(bench_config, in_process=bench.in_process if bench else None)
        status, reason, result = "failed", "", None
        try:
            try:
                instruments.connect()
            except Exception as exc:
                reason = f"cannot connect the instruments: {exc}"
                recorder.event("fault", detail=reason[:200])
                recorder.close("failed", reason)
                return _report(args, path, "failed", reason, None, proto_cls)
            ids = instruments.identities()
            ctx = RunContext(instruments, recorder, settings, sample, simulated=bool(args.sim),
                             assume_yes=args.yes)
            ctx.interlocks = interlocks
            ctx.simulator = bench
            status, reason = run_protocol(protocol, ctx)
            end_meta = {"instruments": ids}
            if bench is not None:
                end_meta["simulation_truth"] = bench.world.truth
            recorder.close(status, reason, end_metadata=end_meta)
        finally:
            if not recorder.closed:
                recorder.close("failed", reason or "interrupted")
            instruments.close()
    finally:
        if bench is not None:
            bench.stop()
    if not args.no_analyze:
        result = _analyze_file(path, proto_cls, write=True)
    return _report(args, path, status, reason, result, proto_cls)


def _analyze_file(path, proto_cls, write: bool):
    import h5py

    from capillab.analysis.runfile import read_run
    from capillab.daq.recorder import write_results

    run = read_run(path)
    try:
        result = proto_cls.analyze(run)
    except (ValueError, KeyError) as exc:
        log.warning("analysis of %s not possible: %s", path, exc)
        return None
    if write:
        with h5py.File(path, "r+") as f:
            write_results(f, _clean(result))
    return result


def _report(args, path, status, reason, result, proto_cls) -> int:
    code = 0 if status == "completed" else 1
    if args.json:
        out = {"run_file": str(path), "status": status}
        if reason:
            out["reason"] = reason
        if result is not None:
            out["analysis"] = result
        print_json(out)
    else:
        print(path)
        if reason:
            print(f"run {status}: {reason}", file=sys.stderr)
        if result is not None:
            print(proto_cls.summary(result))
    return code


# --- analyze / info / runs -------------------------------------------------------------------

def _open_run(path):
    from capillab.analysis.runfile import RunFileError, read_run

    try:
        return read_run(path)
    except RunFileError as exc:
        raise ConfigError(str(exc)) from None


def cmd_analyze(args) -> int:
    from capillab import protocols

    run = _open_run(args.file)
    try:
        proto_cls = protocols.load(run.protocol)
    except KeyError:
        raise ConfigError(f"{args.file}: no analysis for protocol {run.protocol!r}") from None
    try:
        result = proto_cls.analyze(run)
    except (ValueError, KeyError) as exc:
        print(f"{args.file}: cannot analyse ({exc}); status {run.status}", file=sys.stderr)
        return 1
    if run.status == "running":
        print(f"{args.file}: unfinished run (status 'running': the process stopped before closing "
              "the file); analysed the data up to its last flush", file=sys.stderr)
    if args.json:
        print_json(result)
    else:
        print(proto_cls.summary(result))
    return 0 if run.status in ("completed", "running") else 1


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
    if run.status == "running":
        info["note"] = "unfinished: the run never closed its file (crashed or still running)"
    if args.json:
        print_json(info)
        return 0
    for key in ("file", "protocol", "status", "reason", "start_time", "end_time", "operator",
                "format_version", "capillab_version"):
        if info.get(key):
            print(f"{key:>16}: {info[key]}")
    if "note" in info:
        print(f"{'note':>16}: {info['note']}")
    for name, s in info["streams"].items():
        print(f"{'stream':>16}: {name} ({s['samples']} samples, {s['units']})")
    kinds = {}
    for e in run.events:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    print(f"{'events':>16}: " + ", ".join(f"{k} x{v}" for k, v in kinds.items()))
    return 0


def cmd_runs(args) -> int:
    from capillab.analysis.runfile import RunFileError, read_run

    rows = []
    for p in sorted(Path(args.dir).glob("*.h5")):
        try:
            run = read_run(p)
        except RunFileError:
            continue
        rows.append({"file": p.name, "protocol": run.protocol, "status": run.status,
                     "start_time": run.attrs.get("start_time", ""),
                     "duration": run.attrs.get("duration")})
    if args.json:
        print_json(rows)
    else:
        for r in rows:
            dur = f"{r['duration']:.1f} s" if isinstance(r["duration"], float) else "-"
            print(f"{r['file']:<40} {r['protocol']:<12} {r['status']:<10} {r['start_time']:<30} {dur}")
    return 0


def cmd_protocols(args) -> int:
    from capillab import protocols

    names = [args.name] if args.name else list(protocols.PROTOCOLS)
    for name in names:
        try:
            cls = protocols.load(name)
        except KeyError:
            raise ConfigError(f"unknown protocol {name!r} (known: {', '.join(protocols.PROTOCOLS)})") from None
        doc = (cls.__doc__ or sys.modules[cls.__module__].__doc__ or "").strip().splitlines()
        print(f"{name}  (simulated bench: {cls.BENCH})")
        if doc:
            print(f"    {doc[0]}")
        for key, spec in cls.SETTINGS.items():
            default = "(from the bench)" if spec.default is None else spec.default
            unit = f" {spec.unit}" if spec.unit and spec.default is not None else ""
            print(f"    {key:<20} {str(default) + unit:<22} {spec.help}")
        print()
    return 0


def cmd_recover(args) -> int:
    from .recorder import recover

    src = Path(args.file)
    if not src.exists():
        raise ConfigError(f"{src}: no such file")
    try:
        dst = recover(src, args.out)
    except FileExistsError:
        raise ConfigError(f"{args.out or src.stem + '-recovered.h5'} exists; give --out") from None
    except OSError as exc:
        print(f"{src}: cannot recover ({exc})", file=sys.stderr)
        return 1
    print(dst)
    return 0


# --- sim ---------------------------------------------------------------------------------------

def cmd_sim(args) -> int:
    from capillab.simulators.bench import BENCHES, INSTRUMENTS, SimulatedBench

    if args.sim_command == "list":
        for name, text in {**BENCHES, **INSTRUMENTS}.items():
            print(f"{name:<18} {text}")
        return 0
    import signal
    import threading

    if args.name not in BENCHES and args.name not in INSTRUMENTS:
        raise ConfigError(f"unknown bench or instrument {args.name!r} (see 'capillab sim list')")
    if args.listen and args.name in BENCHES:
        raise ConfigError("--listen serves one instrument; a bench picks its own ports")
    try:
        bench = SimulatedBench.start(args.name, listen=args.listen)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    except OSError as exc:
        print(f"cannot serve {args.name}: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *a: stop.set())
    print(bench.toml, flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        bench.stop()
    return 0


# --- parser ------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="capillab", description="capillary-force experiments, run files and models")
    p.add_argument("--version", action="version", version=f"capillab {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="log what the bench is doing")
    p.add_argument("-q", "--quiet", action="store_true", help="only warnings on stderr")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)

    r = sub.add_parser("run", help="run a protocol")
    r.add_argument("protocol")
    r.add_argument("--sim", action="store_true", help="run on the simulated bench")
    r.add_argument("--bench", help="bench config (TOML) for real instruments")
    r.add_argument("--config", help="protocol settings (TOML)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    r.add_argument("--out", default="runs", help="folder for run files (default: runs)")
    r.add_argument("--operator", default="")
    r.add_argument("--yes", action="store_true", help="answer operator prompts at once")
    r.add_argument("--no-analyze", action="store_true", help="skip the analysis after the run")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_run)

    a = sub.add_parser("analyze", help="(re)analyse a run file")
    a.add_argument("file")
    a.add_argument("--json", action="store_true")
    a.set_defaults(func=cmd_analyze)

    i = sub.add_parser("info", help="describe a run file")
    i.add_argument("file")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=cmd_info)

    rl = sub.add_parser("runs", help="list the run files of a folder")
    rl.add_argument("dir", nargs="?", default="runs")
    rl.add_argument("--json", action="store_true")
    rl.set_defaults(func=cmd_runs)

    pr = sub.add_parser("protocols", help="the protocols and their settings")
    pr.add_argument("name", nargs="?")
    pr.set_defaults(func=cmd_protocols)

    rc = sub.add_parser("recover", help="write a clean copy of a run file whose process died")
    rc.add_argument("file")
    rc.add_argument("--out")
    rc.set_defaults(func=cmd_recover)

    s = sub.add_parser("sim", help="simulated benches and instruments")
    ss = s.add_subparsers(dest="sim_command", parser_class=_Parser, required=True)
    ss.add_parser("list", help="list the simulated benches and instruments")
    serve = ss.add_parser("serve", help="serve a bench or one instrument until SIGINT/SIGTERM")
    serve.add_argument("name")
    serve.add_argument("--listen", help="tcp://HOST:PORT (or pty) for a single instrument")
    s.set_defaults(func=cmd_sim)

    from . import image_cli, model_cli

    model_cli.add_parser(sub)
    image_cli.add_parser(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        level = logging.WARNING if args.quiet else (logging.DEBUG if args.verbose else logging.INFO)
        logging.basicConfig(level=level, format="capillab: %(message)s", stream=sys.stderr)
        if not args.command:
            parser.print_help()
            return 2
        return args.func(args)
    except (UsageError, ConfigError) as exc:
        print(f"capillab: {exc}" if not str(exc).startswith("capillab") else str(exc), file=sys.stderr)
        return 2
    except ValueError as exc:   # model domain errors and similar user mistakes
        print(f"capillab: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("capillab: interrupted", file=sys.stderr)
        return 1
    except BrokenPipeError:          # the reader of our output went away (| head)
        return 0


if __name__ == "__main__":
    sys.exit(main())
