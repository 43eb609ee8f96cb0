"""The session: the one composition root. Checking the request, opening the bench, building
the run context, running, analysing and closing happen here, in ``run_session``, which
returns an ``Outcome``. The command line, the live window and the tests all call it.

Everything the user gave is checked before any instrument is opened or any run file is made.
"""
from __future__ import annotations

import json
import logging
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, runtime_checkable

from .bench import BenchConfig, check_bench, check_roles
from .errors import ConfigError, unknown_name
from .operator import AutoOperator, Operator, SimulatedOperator, TerminalOperator, WorldOperator

if TYPE_CHECKING:
    from capillab.protocols.base import Protocol
    from capillab.simulators.registry import SimulatedBench

    from .interlocks import Interlocks

log = logging.getLogger("capillab")


@runtime_checkable
class _World(typing.Protocol):
    """A simulated bench's world (SimulatedBench.world): what it drew is its ``truth``."""

    truth: dict


@dataclass
class RunRequest:
    protocol: str
    bench_file: str | None = None
    sim: bool = False
    config_file: str | None = None
    overrides: dict = field(default_factory=dict)
    out_dir: str = "runs"
    operator_name: str = ""
    assume_yes: bool = False
    analyze: bool = True
    faults: dict = field(default_factory=dict)
    seed: int | None = None        # the simulated bench's imperfect parts (recorded in its truth)
    sample: dict = field(default_factory=dict)   # [sample] keys over the bench's (a campaign's levels)
    # the in-process simulated bench's pace: None as fast as possible, 1.0 real time (--realtime)
    speed: float | None = None


@dataclass
class Outcome:
    run_file: Path | None
    status: str
    reason: str = ""
    analysis: dict | None = None
    analysis_error: str | None = None
    protocol_cls: type[Protocol] | None = None

    @property
    def exit_code(self) -> int:
        return 0 if self.status == "completed" and not self.analysis_error else 1


@dataclass
class Prepared:
    """A checked request: nothing is open and no file exists yet."""

    request: RunRequest
    proto_cls: type[Protocol]
    protocol: Protocol
    settings: dict
    bench: BenchConfig
    bench_text: str
    interlocks: Interlocks
    liquid: dict | None = None
    sim_bench: SimulatedBench | None = None


def load_protocol(name: str):
    import capillab.protocols as protocols

    try:
        return protocols.load(name)
    except KeyError:
        raise unknown_name("protocol", name, protocols.PROTOCOLS, "capillab protocols", key="protocol") from None


def check_bench_file(path: str) -> BenchConfig:
    from .settings import load_toml

    return check_bench(load_toml(path, "bench config"))


def open_bench(sim: str | None = None, bench_file: str | None = None,
               **sim_options) -> tuple[dict, str, SimulatedBench | None]:
    """The bench a request names: (its config table, that table's TOML text, the simulated
    bench serving it or None). ``sim``: the simulated bench or instrument of that name
    (simulators/registry.py; ``sim_options`` as its ``open_bench``'s), else the bench file."""
    if sim:
        from capillab.simulators.registry import REGISTRY
        from capillab.simulators.registry import open_bench as open_simulated

        from .errors import unknown_name

        if sim not in REGISTRY:
            raise unknown_name("simulated bench", sim, list(REGISTRY), "capillab sim list", key="--sim")
        bench = open_simulated(sim, **sim_options)
        return bench.config, bench.toml, bench
    from .settings import load_toml

    if bench_file is None:
        raise ConfigError("give --bench FILE for real instruments, or --sim for the simulated bench")
    return load_toml(bench_file, "bench config"), Path(bench_file).read_text(), None


def prepare(request: RunRequest) -> Prepared:
    """Check the whole request; raise ConfigError listing every problem found."""
    from .disk import check_out, estimate_run_bytes
    from .interlocks import Interlocks
    from .settings import load_toml, rated_problems, resolve_settings

    if request.sim and request.bench_file:
        raise ConfigError("--sim and --bench: give one (the simulated bench, or a bench file)")
    if not request.sim and not request.bench_file:
        raise ConfigError("give --bench FILE for real instruments, or --sim for the simulated bench")
    if request.seed is not None and not request.sim:
        raise ConfigError("--seed draws the simulated bench's parts: it goes with --sim")
    proto_cls = load_protocol(request.protocol)
    check_out(request.out_dir, 0)          # a folder, writable: before a simulated bench starts
    file_settings = load_toml(request.config_file, "protocol config") if request.config_file else {}
    file_settings = file_settings.get("settings", file_settings)
    early = resolve_settings(proto_cls.SETTINGS, file_settings, request.overrides, complete=False)
    if request.sim:
        # before the simulated bench starts; a bench file's own [protocol] table is known only
        # below (nothing is open before execute either way)
        _check_settings(proto_cls, early)
        log.info("starting the simulated %s bench", proto_cls.BENCH)
        raw, text, sim_bench = open_bench(proto_cls.BENCH, faults=request.faults or None,
                                          seed=request.seed, in_process=True, speed=request.speed)
    else:
        raw, text, sim_bench = open_bench(bench_file=request.bench_file)
    if request.sample:
        raw = {**raw, "sample": {**(raw.get("sample") or {}), **request.sample}}
    try:
        bench = check_bench(raw)
        settings = resolve_settings(proto_cls.SETTINGS, bench.protocol, file_settings, request.overrides,
                                    names=("protocol", "settings", "settings"))
        _check_settings(proto_cls, settings)
        rated = rated_problems(proto_cls.SETTINGS, settings, {**proto_cls.ROLES, **proto_cls.OPTIONAL_ROLES},
                               bench.rating)
        if rated:
            raise ConfigError(*rated)
        protocol = proto_cls(settings)
        check_roles(bench, proto_cls.ROLES, proto_cls.OPTIONAL_ROLES)
        check_out(request.out_dir, estimate_run_bytes(protocol, settings, bench.raw))
        interlocks = Interlocks()
        interlocks.add_from_config(bench.interlocks, protocol.streams())
        liquid = None
        if bench.sample.get("liquid"):
            from capillab.analysis.liquids import liquid as find_liquid

            try:
                liquid = find_liquid(bench.sample["liquid"]).as_dict()
            except ValueError as exc:
                raise ConfigError(f"sample.liquid: {exc}") from None
    except BaseException:
        if sim_bench is not None:
            sim_bench.stop()
        raise
    return Prepared(request, proto_cls, protocol, settings, bench, text, interlocks, liquid, sim_bench)


def _check_settings(proto_cls: type[Protocol], settings: dict) -> None:
    """The protocol's checks of its settings alone (``Protocol.check_settings``): a
    ConfigError listing every problem."""
    problems = proto_cls.check_settings(settings)
    if problems:
        raise ConfigError(*problems)


def _operator_for(prepared: Prepared, operator: Operator | None, instruments=None) -> Operator:
    """Who performs the operator's steps: the given operator; the simulated bench's world
    (in-process, or a served bench's ``simulated-world`` link); nobody with --yes; a person."""
    if operator is not None:
        return operator
    if prepared.sim_bench is not None:
        return SimulatedOperator(prepared.sim_bench)
    from capillab.drivers.interfaces import WorldActions

    world = next((i for i in (instruments.by_name.values() if instruments else ())
                  if isinstance(i, WorldActions)), None)
    if world is not None:
        return WorldOperator(world)
    return AutoOperator() if prepared.request.assume_yes else TerminalOperator()


def execute(prepared: Prepared, operator: Operator | None = None, listeners=(),
            on_context=None) -> Outcome:
    """Open the bench, run the protocol, close the file, analyse it."""
    from .engine import RunContext, run_protocol
    from .instruments import Instruments

    req, proto_cls, protocol = prepared.request, prepared.proto_cls, prepared.protocol
    sim = prepared.sim_bench
    try:
        instruments = Instruments(prepared.bench, in_process=sim.in_process if sim else None)
        try:
            recorder, reason = _open_run(prepared, instruments)
            path, status = recorder.path, "failed"
            if recorder.closed:         # the instruments did not open: a failed run, with its file
                return Outcome(path, "failed", reason, protocol_cls=proto_cls)
            try:
                ctx = RunContext(instruments, recorder, prepared.settings, prepared.bench.sample,
                                 operator=_operator_for(prepared, operator, instruments), simulated=bool(req.sim),
                                 max_sample_gap=float(prepared.settings.get("max_sample_gap", 0.1)))
                ctx.interlocks = prepared.interlocks
                ctx.listeners.extend(listeners)
                if on_context is not None:
                    on_context(ctx)
                status, reason = run_protocol(protocol, ctx)
                end_meta = {}
                if sim is not None and isinstance(sim.world, _World):
                    end_meta["simulation_truth"] = sim.world.truth
                status, reason = _close(recorder, status, reason, end_meta)
            finally:
                if not recorder.closed:
                    _close(recorder, "failed", reason or "interrupted", None)
        finally:
            instruments.close()
    finally:
        if sim is not None:
            sim.stop()
    outcome = Outcome(path, status, reason, protocol_cls=proto_cls)
    if req.analyze and recorder.disk_full is None:      # a full disk takes no results
        analyse_into(outcome, write=True)
    return outcome


def _open_run(prepared: Prepared, instruments) -> tuple:
    """(recorder, reason): connect the instruments, then open the run file with their identities
    (model, calibration, stiffness and its std, pixel size) among its first attributes. They are
    queried from the instruments as they open, so they are known before the first sample, and
    a file whose writer dies keeps them: an HDF5 file in SWMR mode takes no new attribute, and
    the ones written at the close are lost with the process. Instruments that do not open give a
    failed run's file, already closed, and the reason."""
    from .recorder import RunRecorder, unique_run_path

    req, proto_cls, protocol = prepared.request, prepared.proto_cls, prepared.protocol
    path = unique_run_path(req.out_dir, proto_cls.NAME)
    metadata = {
        "operator": req.operator_name, "sample": prepared.bench.sample, "settings": prepared.settings,
        "protocol_config": json.dumps(prepared.settings, default=float),
        # a served simulated bench (`capillab sim serve`) says so in its own [bench] table:
        # its run is as simulated as an in-process one, only on the wall clock
        "bench_config": prepared.bench_text, "simulated": bool(req.sim or prepared.bench.simulated),
        "settings_units": {k: spec.unit for k, spec in proto_cls.SETTINGS.items()
                           if k in prepared.settings and spec.unit},
    }
    if prepared.liquid:
        metadata["liquid"] = prepared.liquid

    def recorder(meta: dict) -> RunRecorder:
        return RunRecorder(path, proto_cls.NAME, meta, protocol.streams(), images=protocol.images(prepared.bench.raw))

    try:
        instruments.connect()
        # queried with the connection: a query that fails, or an interrupt in it, takes the
        # same ways out as a failed connect (a failed run's file saying why)
        identities = instruments.identities()
    except Exception as exc:   # any failure to open is a failed run, with its file
        reason = f"cannot connect the instruments: {exc}"
        rec = recorder(metadata)
        rec.event("fault", detail=reason[:200])
        rec.close("failed", reason)
        return rec, reason
    except BaseException:      # interrupted while the instruments open: the file says so
        recorder(metadata).close("failed", "interrupted")
        raise
    return recorder({**metadata, "instruments": identities}), ""


def _close(recorder, status: str, reason: str, end_meta: dict | None) -> tuple[str, str]:
    """Close the run file; a disk that filled makes the run failed with its reason (the file
    closed ``failed``, or left for ``capillab recover`` when even that found no room)."""
    from .disk import DiskFull

    try:
        recorder.close(status, reason, end_metadata=end_meta)
    except DiskFull as exc:       # its text begins with the disk_full that stopped the run
        seen = recorder.disk_full and recorder.disk_full in reason
        return "failed", str(exc) if seen or not reason else f"{reason}; {exc}"
    return status, reason


def analyse_into(outcome: Outcome, write: bool) -> None:
    """Analyse the run file of ``outcome``; a failed analysis is ``analysis_error``."""
    from capillab.analysis.runfile import read_run

    if outcome.run_file is None or outcome.protocol_cls is None:
        outcome.analysis_error = "no run file to analyse"
        return
    try:
        run = read_run(outcome.run_file)
        result = outcome.protocol_cls.analyze(run)
    except Exception as exc:   # any analysis failure is reported, never a traceback
        outcome.analysis_error = f"{type(exc).__name__}: {exc}"
        log.warning("analysis of %s failed: %s", outcome.run_file, outcome.analysis_error)
        return
    outcome.analysis = result
    if write and not _results_written(outcome.run_file, run.protocol, result):
        outcome.analysis_error = "results not written to the run file: its disk is full"


def _results_written(path, protocol: str, result: dict) -> bool:
    """Write the analysis into the run file (v000, the results, the default plot); a disk
    without room for it is a logged warning, never a traceback."""
    import h5py

    from capillab.analysis.versions import write_version

    from .disk import is_enospc
    from .nexus import write_default_plot
    from .output import clean
    from .recorder import write_results

    result = clean(result)           # once: the three writers below only read it
    try:
        write_version(path, result, {}, {}, number=0)   # v000: the run's own
        with h5py.File(path, "r+") as f:
            write_results(f, result)
            write_default_plot(f, protocol, result)
    except (OSError, RuntimeError) as exc:
        if not is_enospc(exc):
            raise
        log.warning("analysis of %s not written: disk full", path)
        return False
    return True


def run_session(request: RunRequest, operator: Operator | None = None, listeners=(),
                on_context=None) -> Outcome:
    """Check, run and analyse: the whole of ``capillab run``."""
    return execute(prepare(request), operator, listeners, on_context)
