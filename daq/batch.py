"""Reanalysis of one run file or many: the work of ``capillab analyze``. One file is analysed
in this process; many are analysed on dask.distributed (a LocalCluster of ``jobs`` worker
processes, or the scheduler at ``scheduler``), each task opening its file read-only, and the
results come back as one table. A bad file is reported in its row, never fatal."""
from __future__ import annotations

import math
from pathlib import Path

from .errors import ConfigError

HEADLINE = ("pull_off_force_mean", "pull_off_force_std", "model_pull_off_force", "cycles",
            "stiffness", "damping", "mass", "lateral_stiffness", "tau_c", "tau_d", "pixel_size",
            # afm-pull-off: the slope of pull-off force against humidity; capillary-rise: heights
            "slope", "slope_std", "model_slope", "cantilever_stiffness", "equilibrium_height",
            "jurin_height", "static_angle", "acoustic_pressure", "wire_stiffness",
            "stiffness_z", "stiffness_x", "resonance", "damping_ratio", "sensitivity",
            "advancing_angle", "receding_angle", "hysteresis", "hanging_height_ratio",
            "contact_angle",
            # granular-evaporation: its drying curve, a nested result
            "evaporation.rate", "evaporation.rate_std", "evaporation.critical_water_content",
            "evaporation.equilibrium_water_content")


def run_files(args: list[str]) -> list[Path]:
    """Files named, and the ``*.h5`` of folders named, in order; a missing one is a ConfigError."""
    out: list[Path] = []
    for a in args:
        p = Path(a)
        if p.is_dir():
            out += sorted(p.glob("*.h5"))
        elif p.exists():
            out.append(p)
        else:
            raise ConfigError(f"{a}: no such file or folder")
    if not out:
        raise ConfigError(f"no run files in {', '.join(args)}")
    return out


def acquisition_problems(protocol_cls, keys) -> list[str]:
    """One line per setting among ``keys`` that a reanalysis cannot change: every setting of
    the protocol outside its ``ANALYSIS_SETTINGS`` is an acquisition setting, how the bench was
    driven (the ``RECORD_SETTINGS`` among them are read by the analysis as recorded). Keys the
    protocol lacks are left to the schema's own "unknown setting"."""
    allowed = sorted(protocol_cls.ANALYSIS_SETTINGS)
    can = (f"{protocol_cls.NAME}'s analysis settings: {', '.join(allowed)}" if allowed
           else f"{protocol_cls.NAME}'s analysis takes no setting")
    out = []
    for key in keys:
        if key not in protocol_cls.SETTINGS or key in protocol_cls.ANALYSIS_SETTINGS:
            continue
        why = ("the analysis reads the value recorded" if key in protocol_cls.RECORD_SETTINGS
               else "how the bench was driven")
        out.append(f"settings.{key}: an acquisition setting ({why}), which a reanalysis cannot change ({can})")
    return out


def check_overrides(protocol_cls, settings: dict, sample: dict, recorded_sample: dict) -> tuple[dict, dict]:
    """Overrides parsed and range-checked like a run's own (units allowed), settings only among
    the protocol's analysis settings; ConfigError lists every problem."""
    from .sample import validate_sample
    from .settings import resolve_settings

    problems = acquisition_problems(protocol_cls, settings)
    # an acquisition setting is refused whatever its value: one line for it, not two
    settings = {k: v for k, v in settings.items()
                if k not in protocol_cls.SETTINGS or k in protocol_cls.ANALYSIS_SETTINGS}
    parsed_settings = {}
    if settings:
        try:
            full = resolve_settings(protocol_cls.SETTINGS, settings, complete=False)
            parsed_settings = {k: full[k] for k in settings}
        except ConfigError as exc:
            problems += exc.problems
    parsed_sample = {}
    if sample:
        try:
            merged = validate_sample({**recorded_sample, **sample})
            parsed_sample = {k: merged[k] for k in sample}
        except ConfigError as exc:
            problems += exc.problems
    if problems:
        raise ConfigError(*problems)
    return parsed_settings, parsed_sample


#: said of an unfinished file without its instruments' identities whose analysis did not say
#: itself what it took instead
NO_IDENTITIES = ("the run file holds no instrument identities (its writer stopped before the end of the run, "
                 "and wrote them only at the close): calibrations and tolerances the analysis reads from them "
                 "are missing, and so is their share of the uncertainties")


def _flag_missing_identities(run, result: dict) -> None:
    """``instrument_flags`` for an unfinished file without identities (written before the session
    recorded them as the file opens), unless the protocol's analysis flagged them itself."""
    from capillab.analysis.budget import has_identities

    if not has_identities(run) and not result.get("instrument_flags"):
        result["instrument_flags"] = [NO_IDENTITIES]


def analyse_path(path: str, settings: dict | None = None, sample: dict | None = None,
                 write: bool = False) -> dict:
    """One file's reanalysis: {file, protocol, status, ok, error, result, changed, version}."""
    import capillab.protocols as protocols
    from capillab.analysis.reanalysis import reanalyze
    from capillab.analysis.runfile import RunFileError, read_run

    row = {"file": str(path), "ok": False, "error": "", "protocol": "", "status": ""}
    try:
        run = read_run(path)
    except RunFileError as exc:
        row["error"] = str(exc)
        row["file_error"] = True
        return row
    row.update(protocol=run.protocol, status=run.status)
    try:
        proto = protocols.load(run.protocol)
    except KeyError:
        row["error"] = f"no analysis for protocol {run.protocol!r}"
        return row
    try:
        recorded = run.meta("sample", {})
        s, m = check_overrides(proto, settings or {}, sample or {},
                               recorded if isinstance(recorded, dict) else {})
        result, changed = reanalyze(run, proto, s, m)
    except ConfigError as exc:
        row["error"] = "; ".join(exc.problems)
        row["config_error"] = True
        return row
    except Exception as exc:   # any analysis failure is this file's row, never the batch's end
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    if run.unfinished and isinstance(result, dict):
        result.setdefault("unfinished", True)
        _flag_missing_identities(run, result)
    row.update(ok=True, result=result, changed=changed)
    if write:
        if run.opened == "swmr":
            row["error"] = "not written: the file is still open for writing (or crashed); recover it first"
            return row
        import h5py

        from capillab.analysis.versions import write_version

        from .output import clean
        from .recorder import write_results

        row["version"] = write_version(path, clean(result), {"settings": s, "sample": m}, changed)
        from .nexus import write_default_plot

        with h5py.File(path, "r+") as f:
            write_results(f, clean(result))
            write_default_plot(f, run.protocol, clean(result))
    return row


def headline(row: dict) -> dict:
    """A table row: the file, its status and the protocol's headline results."""
    out = {"file": Path(row["file"]).name, "protocol": row.get("protocol", ""),
           "status": row.get("status", ""), "ok": row["ok"], "error": row.get("error", "")}
    result = row.get("result") or {}
    units = result.get("units")
    if not isinstance(units, dict):
        units = {}
    from capillab.analysis.tables import flat_scalars, unit_of

    flat = flat_scalars(result) if isinstance(result, dict) else {}
    shown = {}
    for key in HEADLINE:
        v = flat.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out[key] = v if math.isfinite(v) else None
            shown[key] = unit_of(key, units)
    out["units"] = shown
    return out


#: how long a ``--scheduler`` address may take to answer before the batch gives up
SCHEDULER_TIMEOUT = "5s"


def quiet_dask() -> None:
    """dask's loggers at warning level unless capillab runs with ``-v`` (its root logger at
    debug): a batch prints its table, not the cluster's life story. The worker processes get
    the same level through dask's configuration."""
    import logging

    import dask.config

    if logging.getLogger().getEffectiveLevel() <= logging.DEBUG:
        return
    for name in ("distributed", "bokeh", "tornado"):
        logging.getLogger(name).setLevel(logging.WARNING)
    dask.config.set({"logging": {"distributed": "warning", "bokeh": "error", "tornado": "error"}})


def analyse_many(paths: list[Path], settings: dict, sample: dict, write: bool, jobs: int = 1,
                 scheduler: str | None = None, progress: bool = True) -> list[dict]:
    """Every file's row, in the order given. ``jobs`` > 1 or a ``scheduler`` runs on
    dask.distributed; otherwise in this process."""
    from tqdm import tqdm

    if jobs <= 1 and not scheduler:
        return [analyse_path(str(p), settings, sample, write)
                for p in tqdm(paths, disable=not progress, unit="file")]
    import logging

    import dask.config
    from dask.distributed import Client, LocalCluster, as_completed

    quiet_dask()
    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise ConnectionError(f"--scheduler {scheduler}: no dask scheduler answered within "
                                  f"{SCHEDULER_TIMEOUT} ({type(exc).__name__})") from None
    else:
        # no dashboard: dashboard_address None turns off its pages, and the scheduler's own
        # HTTP server (health, metrics) listens on a free loopback port instead of :8787
        with dask.config.set({"distributed.scheduler.dashboard.address": "127.0.0.1:0"}):
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                   # distributed annotates str, but documents None as "no dashboard"
                                   dashboard_address=None,  # pyright: ignore[reportArgumentType]
                                   host="127.0.0.1",
                                   scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        client = Client(cluster)
    try:
        futures = [client.submit(analyse_path, str(p), settings, sample, write, pure=False) for p in paths]
        index = {f.key: i for i, f in enumerate(futures)}
        rows: list[dict | None] = [None] * len(paths)
        for fut in tqdm(as_completed(futures), total=len(futures), disable=not progress, unit="file"):
            try:
                rows[index[fut.key]] = fut.result()
            except Exception as exc:   # a worker lost with its task: that file's row says so
                i = index[fut.key]
                rows[i] = {"file": str(paths[i]), "ok": False, "error": f"{type(exc).__name__}: {exc}"}
        return [r for r in rows if r is not None]     # as_completed yields every future: all set
    finally:
        client.close()
        if cluster is not None:
            # our own workers, done: one slow to exit on a loaded machine is killed, which is
            # shutdown, not news (its warning stays under -v)
            if logging.getLogger().getEffectiveLevel() > logging.DEBUG:
                logging.getLogger("distributed.nanny").setLevel(logging.ERROR)
            cluster.close()
