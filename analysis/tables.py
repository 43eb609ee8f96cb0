"""Run files as tables for the ecosystem (pandas, xarray) and the files analysts exchange
(CSV, netCDF, Parquet). Streams keep their own time bases; they are put on a common one only
when asked, and the method is named in the result's attributes."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from .runfile import Run

RESAMPLE = ("linear", "nearest", "previous")


def common_time(run: Run, rate: float | None = None) -> np.ndarray:
    """The overlap of every stream's span, at ``rate`` (default: the fastest stream's)."""
    spans = [(s.time[0], s.time[-1], len(s.time)) for s in run.streams.values() if len(s.time) > 1]
    if not spans:
        return np.zeros(0)
    t0, t1 = max(a for a, _, _ in spans), min(b for _, b, _ in spans)
    if rate is None:
        rate = max((n - 1) / (b - a) for a, b, n in spans if b > a)
    if not (t1 > t0 and rate > 0 and math.isfinite(rate)):
        return np.zeros(0)
    return t0 + np.arange(int((t1 - t0) * rate) + 1) / rate


def _resample(t, v, t_new, method: str) -> np.ndarray:
    if method == "linear":
        return np.interp(t_new, t, v)
    idx = np.searchsorted(t, t_new, side="right") - 1
    if method == "nearest":
        right = np.clip(idx + 1, 0, len(t) - 1)
        left = np.clip(idx, 0, len(t) - 1)
        idx = np.where(np.abs(t[right] - t_new) < np.abs(t_new - t[left]), right, left)
    return v[np.clip(idx, 0, len(t) - 1)]


def to_xarray(run: Run, resample: str | None = None, rate: float | None = None):
    """An ``xarray.Dataset``: each stream a variable with its units. Without ``resample`` each
    has its own time coordinate ``time_<stream>``; with it, one ``time`` coordinate and the
    method in ``attrs['resampling']``."""
    import xarray as xr

    attrs = {"protocol": run.protocol, "status": run.status, "run_file": str(run.path)}
    if resample is None:
        data = {n: xr.DataArray(s.value, dims=[f"time_{n}"], coords={f"time_{n}": s.time},
                                attrs={"units": s.units}) for n, s in run.streams.items()}
        return xr.Dataset(data, attrs=attrs)
    if resample not in RESAMPLE:
        raise ValueError(f"resample must be one of {', '.join(RESAMPLE)}, got {resample!r}")
    t = common_time(run, rate)
    data = {n: ("time", _resample(s.time, s.value, t, resample), {"units": s.units})
            for n, s in run.streams.items() if len(s.time)}
    ds = xr.Dataset(data, coords={"time": ("time", t, {"units": "s"})}, attrs=attrs)
    ds.attrs["resampling"] = f"{resample} onto {len(t)} common times"
    return ds


def to_dataframe(run: Run, resample: str | None = None, rate: float | None = None):
    """A ``pandas.DataFrame``: long form (stream, time, value, units) without ``resample``;
    one column per stream on a common time index with it."""
    import pandas as pd

    if resample is None:
        parts = [pd.DataFrame({"stream": n, "time": s.time, "value": s.value, "units": s.units})
                 for n, s in run.streams.items()]
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(
            columns=["stream", "time", "value", "units"])
    ds = to_xarray(run, resample, rate)
    df = pd.DataFrame({f"{n} ({ds[n].attrs['units']})": ds[n].values for n in ds.data_vars},
                      index=pd.Index(ds["time"].values, name="time (s)"))
    df.attrs["resampling"] = ds.attrs["resampling"]
    return df


def results_table(results: dict) -> list[dict]:
    """Per-cycle rows (lists of equal length) and one row of scalars, those of nested results
    under dotted keys (``evaporation.rate``); lists of records are in :func:`item_tables`."""
    units = results.get("units") or {}
    lists = {k: v for k, v in results.items() if isinstance(v, list) and v
             and all(isinstance(x, (int, float)) or x is None for x in v)}
    n = max((len(v) for v in lists.values()), default=0)
    per = {k: v for k, v in lists.items() if len(v) == n}
    rows = [{_label(k, units): v[i] for k, v in per.items()} | {"row": i + 1} for i in range(n)]
    scalars = {_label(k, units): v for k, v in flat_scalars(results).items()
               if isinstance(v, (int, float, str)) and not isinstance(v, bool)}
    if scalars:
        rows.append({"row": "run"} | scalars)
    return rows


def _leaves(results: dict, prefix: str = ""):
    """(dotted key, value) of every result that is not a dict, a nested result's under its
    dotted key (``evaporation.rate``); the ``units`` map left out."""
    for k, v in results.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            if key != "units":
                yield from _leaves(v, f"{key}.")
        else:
            yield key, v


def flat_scalars(results: dict) -> dict:
    """Every scalar result (number, text or None), a nested result's under its dotted key
    (``evaporation.rate``, ``laws.static.theta_s``), a list of texts (``flags``) as one text
    joined by "; "; ``units`` left out."""
    out: dict = {}
    for key, v in _leaves(results):
        if v is None or isinstance(v, (int, float, str)):
            out[key] = v
        elif isinstance(v, list) and v and all(isinstance(x, str) for x in v):
            out[key] = "; ".join(v)
    return out


def _record(x) -> bool:
    return isinstance(x, dict) and bool(x) and all(v is None or isinstance(v, (int, float, str))
                                                   for v in x.values())


def item_tables(results: dict) -> dict[str, list[dict]]:
    """Each result that is a list of records (dicts of numbers, text or None: an uncertainty
    budget's components, a run's failures or cycles) as a table, a row per item; a nested
    result's under its dotted key (``evaporation.rate_budget``); a list of such lists (a
    budget per cycle) as one table whose ``list_index`` says which list a row is from."""
    out: dict[str, list[dict]] = {}
    for key, v in _leaves(results):
        if not isinstance(v, list) or not v:
            continue
        if all(_record(x) for x in v):
            out[key] = v
        elif all(isinstance(x, list) and all(_record(y) for y in x) for x in v) and any(v):
            out[key] = [{"list_index": i, **rec} for i, recs in enumerate(v) for rec in recs]
    return out


def unit_of(key: str, units: dict) -> str:
    """A result's units: by its key, else by its last dotted part (a nested result's units
    are keyed by their own name); a standard uncertainty's are its value's."""
    for k in (key, key.rsplit(".", 1)[-1]):
        if units.get(k):
            return str(units[k])
    return unit_of(key[:-4], units) if key.endswith("_std") else ""


def column_unit(table: str, column: str, units: dict) -> str | None:
    """The units of a column of a result's table (:func:`item_tables`). In an uncertainty
    budget (``X_budget``, analysis.budget) a contribution is in X's units and its share in
    percent; its inputs' values and stds each have their own input's units (None: no one unit
    for the column). Elsewhere a column's units are its key's."""
    if table.endswith("_budget"):
        if column == "contribution":
            return unit_of(table[: -len("_budget")], units)
        if column == "percent":
            return "percent"
        if column in ("value", "std", "sensitivity"):
            return None
    return unit_of(column, units)


def _label(key: str, units: dict) -> str:
    unit = unit_of(key, units)
    return f"{key} ({unit})" if unit else key


EXPORT_FORMATS = ("csv", "netcdf", "parquet", "tidy-csv")
CONVENTIONS = "CF-1.8"


def _numbers(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number_list(value) -> bool:
    return isinstance(value, list) and bool(value) and all(_numbers(x) or x is None for x in value)


def run_metadata(run: Run) -> dict:
    """What every export carries about its run: uid, protocol, status, times, operator, sample
    (with units), settings (with units), code identity, format version, the source file."""
    meta = {"uid": run.uid}
    meta.update({k: run.meta(k) for k in ("protocol", "status", "reason", "start_time", "end_time",
                                          "duration", "operator", "sample", "settings",
                                          "capillab_version", "format_version")})
    meta["sample_units"] = run.sample_units()
    meta["settings_units"] = run.settings_units()
    software = run.meta("software")
    if isinstance(software, dict):
        meta["software"] = software
    meta["run_file"] = Path(run.path).name
    meta.update(analysis_identity(run))
    return meta


def analysis_identity(run: Run) -> dict:
    """Which analysis version the run's results are (analysis/versions.py): ``analysis_version``
    (its number), ``analysis_versions`` (how many there are), ``analysis_created`` and
    ``analysis_changed`` (``{key: [recorded, used]}``: the settings and sample values it used
    instead of the recorded ones, which the sample and settings above still show); {} when the
    file has no version."""
    from .versions import list_versions

    try:
        versions = list_versions(run.path)
    except (OSError, KeyError, ValueError):
        return {}
    if not versions:
        return {}
    last = versions[-1]
    return {"analysis_version": last["version"], "analysis_versions": len(versions),
            "analysis_created": last.get("created"), "analysis_changed": last.get("changed") or {}}


def _cf_time_units(run: Run) -> str:
    """CF time units: "seconds since <start_time>" (UDUNITS form, UTC)."""
    import datetime as dt

    start = str(run.attrs.get("start_time", "") or "")
    try:
        t = dt.datetime.fromisoformat(start).astimezone(dt.UTC)
    except ValueError:
        return "s"
    return f"seconds since {t.strftime('%Y-%m-%d %H:%M:%S.%f')[:-3]} +00:00"


def cf_units(units: str) -> str:
    """capillab's units text as UDUNITS-2 units, which the CF conventions require (CF 1.8,
    section 3.1): dimensionless is "1" (also "fraction ..."), "deg" is "degree", a pixel is a
    count ("m/px" is "m"), "X per unit Y" of a dimensionless Y is "X"."""
    u = (units or "").strip()
    if u in ("", "-") or u.startswith("fraction"):
        return "1"
    u = re.sub(r"\s+per unit\b.*$", "", u)
    # "kg water / kg grains" is a ratio of one unit: dimensionless (UDUNITS would read "water"
    # and "grains" as units of their own)
    u = re.sub(r"^(\S+) [A-Za-z ]+ / \1 [A-Za-z ]+$", "1", u)
    # "s since wetting" is a duration in s: "since" a date (CF's time units) only before a digit
    u = re.sub(r"\s+since\s+(?!\d).*$", "", u)
    u = re.sub(r"\bdeg\b", "degree", u)
    u = re.sub(r"\s*/\s*px\b", "", u)
    u = re.sub(r"\bpx\b", "1", u)
    return u or "1"


def _nc_name(key: str) -> str:
    """A result's netCDF variable: ``result_`` and its key, dots and dashes as underscores
    (CF 1.8, section 2.3: letters, digits and underscores)."""
    return "result_" + re.sub(r"[^A-Za-z0-9_]", "_", key)


def _cf_attrs(units: str, long_name: str) -> dict:
    """``units`` (UDUNITS) and ``long_name``; capillab's own text in ``comment`` when the two
    differ, so nothing a person wrote is lost."""
    attrs = {"units": cf_units(units), "long_name": long_name}
    if units and units != attrs["units"]:
        attrs["comment"] = f"units as capillab states them: {units}"
    return attrs


def to_netcdf_dataset(run: Run):
    """The whole run as one CF-style ``xarray.Dataset`` (``Conventions`` = CF-1.8): each stream
    on its own time coordinate ``time_<stream>`` ("seconds since START"), the events (dimension
    ``event``), the numeric results (``result_<key>``; per-item lists on ``result_<n>``
    dimensions, ``ancillary_variables`` naming their ``_std``) and the numeric sample values
    (``sample_<key>``), every numeric variable with UDUNITS-2 ``units`` (:func:`cf_units`), text
    as character arrays; the rest of the metadata in global attributes (dicts as JSON text)."""
    import xarray as xr

    tu = _cf_time_units(run)
    data, coords = {}, {}
    for n, s in run.streams.items():
        coords[f"time_{n}"] = (f"time_{n}", np.asarray(s.time, float),
                               {"units": tu, "calendar": "standard", "standard_name": "time",
                                "axis": "T", "long_name": f"sample times of {n} (run clock)"})
        data[n] = (f"time_{n}", np.asarray(s.value, float),
                   _cf_attrs(s.units, n) | {"rate": float(s.rate) if math.isfinite(s.rate) else -1.0})
    ev = run.events
    coords["event_time"] = ("event", np.array([e.time for e in ev], float),
                            {"units": tu, "calendar": "standard", "standard_name": "time",
                             "long_name": "event times"})
    data["event_kind"] = ("event", np.array([e.kind for e in ev], dtype=object),
                          {"long_name": "event kind (analysis.events.EventKind)"})
    data["event_cycle"] = ("event", np.array([e.cycle for e in ev], dtype="int32"),
                           {"units": "1", "long_name": "cycle number, -1 outside cycles"})
    data["event_detail"] = ("event", np.array([e.detail for e in ev], dtype=object),
                            {"long_name": "event detail (text for people)"})
    ev_units = {e.units for e in ev if e.units}
    data["event_value"] = ("event", np.array([e.value for e in ev], float),
                           {"units": cf_units(ev_units.pop()) if len(ev_units) == 1 else "1",
                            "long_name": "number carried by the event (NaN: none)",
                            "comment": "the units of each event's value are in event_units"})
    data["event_units"] = ("event", np.array([e.units for e in ev], dtype=object),
                           {"long_name": "units of event_value, per event"})
    results = run.results or {}
    units = results.get("units") if isinstance(results.get("units"), dict) else {}
    scalars = flat_scalars(results)
    values = scalars | {k: v for k, v in results.items() if _number_list(v)}
    for key, value in values.items():
        name = _nc_name(key)
        attrs = _cf_attrs(unit_of(key, units), f"result {key}")
        if f"{key}_std" in values:
            attrs["ancillary_variables"] = _nc_name(f"{key}_std")
        if key.endswith("_std"):
            attrs["long_name"] = f"standard uncertainty of {key[:-4]}"
        if _numbers(value):
            data[name] = ((), float(value), attrs)
        elif _number_list(value):
            arr = np.array([np.nan if x is None else x for x in value], float)
            data[name] = (f"result_{len(arr)}", arr, attrs)
    for table, rows in item_tables(results).items():
        for column in dict.fromkeys(c for r in rows for c in r):
            cells = [r.get(column) for r in rows]
            dim = _nc_name(f"{table}_item")
            unit = column_unit(table, column, units)
            attrs = _cf_attrs(unit or "", f"result {table}, each item's {column}")
            if all(_numbers(c) or c is None for c in cells):
                if unit is None:          # each row in its own input's units: no one CF unit
                    continue
                data[_nc_name(f"{table}.{column}")] = (
                    dim, np.array([np.nan if c is None else c for c in cells], float), attrs)
            else:
                data[_nc_name(f"{table}.{column}")] = (
                    dim, np.array(["" if c is None else str(c) for c in cells], dtype=object),
                    {"long_name": attrs["long_name"]})
    sample = run.meta("sample", {}) or {}
    sample_units = run.sample_units()
    if isinstance(sample, dict):
        for key, value in sample.items():
            if _numbers(value):
                data[f"sample_{key}"] = ((), float(value),
                                         _cf_attrs(str(sample_units.get(key, "")), f"sample {key}"))
    meta = run_metadata(run)
    attrs = {"Conventions": CONVENTIONS,
             "title": f"capillab {run.protocol} run {run.uid}",
             "source": f"capillab {meta.get('capillab_version') or ''}".strip(),
             "history": f"exported from {Path(run.path).name} by capillab",
             "references": "docs/run-file.md"}
    for key, value in meta.items():
        if value is None:
            continue
        attrs[key] = value if isinstance(value, (str, int, float)) and not isinstance(value, bool) \
            else json.dumps(value, default=str)
    for key, value in (sample.items() if isinstance(sample, dict) else ()):
        if isinstance(value, str):
            attrs[f"sample_{key}"] = value
    for key, value in scalars.items():
        if isinstance(value, str):     # texts (a status, a model's name, the flags) as attributes
            attrs[_nc_name(key)] = value
    return xr.Dataset(data, coords=coords, attrs=attrs)


def events_table(run: Run):
    import pandas as pd

    return pd.DataFrame({"time": [e.time for e in run.events], "kind": [e.kind for e in run.events],
                         "cycle": [e.cycle for e in run.events],
                         "value": [e.value for e in run.events],
                         "units": [e.units for e in run.events],
                         "detail": [e.detail for e in run.events]},
                        columns=["time", "kind", "cycle", "value", "units", "detail"])


def _write_parquet(df, path: Path, units: dict, meta: dict) -> None:
    """A table with each column's units in its field metadata and the run's metadata (JSON,
    key ``capillab``) in the schema metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    fields = [f.with_metadata({"units": units[f.name]}) if units.get(f.name) else f
              for f in table.schema]
    schema = pa.schema(fields, metadata={**(table.schema.metadata or {}),
                                         b"capillab": json.dumps(meta, default=str).encode()})
    pq.write_table(table.cast(schema), path)


def _tidy(run: Run):
    """One long table: every stream sample, event and numeric result, one row each."""
    import pandas as pd

    parts = [pd.DataFrame({"kind": "stream", "name": n, "time": s.time, "value": s.value,
                           "units": s.units, "cycle": -1, "detail": ""})
             for n, s in run.streams.items()]
    if run.events:
        ev = events_table(run)
        parts.append(pd.DataFrame({"kind": "event", "name": ev["kind"], "time": ev["time"],
                                   "value": ev["value"], "units": ev["units"], "cycle": ev["cycle"],
                                   "detail": ev["detail"]}))
    results = run.results or {}
    units = results.get("units") if isinstance(results.get("units"), dict) else {}
    rows = []
    for key, value in flat_scalars(results).items():
        if _numbers(value):
            rows.append(("result", key, math.nan, float(value), unit_of(key, units), -1, ""))
    for key, value in results.items():
        if _number_list(value):
            rows += [("result", key, math.nan, math.nan if x is None else float(x),
                      unit_of(key, units), i, "") for i, x in enumerate(value)]
    for table, items in item_tables(results).items():
        for i, item in enumerate(items):
            # an item's text (a budget component's name, type and source) goes with its numbers
            text = "; ".join(f"{k}={v}" for k, v in item.items() if isinstance(v, str))
            rows += [("result", f"{table}.{k}", math.nan, float(v), column_unit(table, k, units) or "", i, text)
                     for k, v in item.items() if _numbers(v)]
    if rows:
        parts.append(pd.DataFrame(rows, columns=["kind", "name", "time", "value", "units", "cycle",
                                                 "detail"]))
    if not parts:
        return pd.DataFrame(columns=["kind", "name", "time", "value", "units", "cycle", "detail"])
    return pd.concat(parts, ignore_index=True)


def _export_item_tables(run: Run, prefix: Path, fmt: str, meta: dict) -> list[Path]:
    """Each list of records among the results (:func:`item_tables`) as its own table,
    ``<stem>.results.<name>.csv`` (columns labelled with their units) or ``.parquet``."""
    import pandas as pd

    results = run.results or {}
    units = results.get("units") if isinstance(results.get("units"), dict) else {}
    written = []
    for table, items in item_tables(results).items():
        df = pd.DataFrame(items)
        df.insert(0, "item", range(len(df)))
        p = prefix.with_name(f"{prefix.name}.{table}.{'csv' if fmt == 'csv' else 'parquet'}")
        unit = {c: column_unit(table, c, units) or "" for c in df.columns if c != "item"}
        if fmt == "csv":
            df.rename(columns={c: f"{c} ({u})" if u else c for c, u in unit.items()}).to_csv(p, index=False)
        else:
            _write_parquet(df, p, unit, meta | {"table": f"results.{table}"})
        written.append(p)
    return written


def netcdf_writer() -> str:
    """The xarray engine that writes netCDF: netCDF4 (Unidata's own C library, the reference
    implementation; about five times less CPU per variable) when it is installed, else
    h5netcdf (a dependency; Python over h5py). Both write the same netCDF4/HDF5 format, which
    either reads."""
    import importlib.util

    return "netcdf4" if importlib.util.find_spec("netCDF4") is not None else "h5netcdf"


def export(run: Run, out_dir: str | Path, fmt: str = "csv", netcdf_engine: str | None = None) -> list[Path]:
    """The run as files other tools read, each carrying the run's uid and metadata:

    - ``csv``: one file per stream (``time (s)``, ``<name> (<units>)``), ``.events.csv``,
      ``.results.csv`` (nested results under dotted keys), ``.results.<name>.csv`` for each
      result that is a list of records (an uncertainty budget, a run's failures) and a
      ``.metadata.json`` sidecar;
    - ``parquet``: the same tables as Parquet, plain column names with ``units`` in each
      field's metadata and the run's metadata (``capillab``, JSON) in the schema's, plus the
      sidecar;
    - ``netcdf``: one netCDF4/HDF5 file holding streams, events, results and sample, CF-style
      (:func:`to_netcdf_dataset`), written by ``netcdf_engine`` (default :func:`netcdf_writer`);
    - ``tidy-csv``: one CSV, a ``# key: value`` metadata header then one row per stream sample,
      event and result (kind, name, time, value, units, cycle, detail).
    """
    import pandas as pd

    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"format must be one of {', '.join(EXPORT_FORMATS)}, got {fmt!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = Path(run.path).stem
    meta = run_metadata(run)
    written = []
    if fmt == "netcdf":
        p = out / f"{stem}.nc"
        ds = to_netcdf_dataset(run)
        # text as character arrays (CF 1.8, section 2.2): readers and checkers that know no
        # variable-length strings (the CF checker, netCDF-3 era tools) read them too
        enc = {n: {"dtype": "S1"} for n, v in ds.variables.items() if v.dtype == object}
        engine = netcdf_engine or netcdf_writer()
        ds.to_netcdf(p, engine=engine, encoding=enc, **({"invalid_netcdf": False} if engine == "h5netcdf" else {}))
        return [p]
    if fmt == "tidy-csv":
        p = out / f"{stem}.tidy.csv"
        with open(p, "w", newline="") as fh:
            for key, value in meta.items():
                text = value if isinstance(value, str) else json.dumps(value, default=str)
                fh.write(f"# {key}: {' '.join(str(text).split())}\n")
            fh.write("# columns: kind (stream, event, result), name, time (s, run clock), value, "
                     "units, cycle (-1: none; the item index for per-item results), detail\n")
            _tidy(run).to_csv(fh, index=False)
        return [p]
    for name, s in run.streams.items():
        if fmt == "csv":
            p = out / f"{stem}.{name}.csv"
            pd.DataFrame({"time (s)": s.time, f"{name} ({s.units})": s.value}).to_csv(p, index=False)
        else:
            p = out / f"{stem}.{name}.parquet"
            _write_parquet(pd.DataFrame({"time": s.time, name: s.value}), p,
                           {"time": "s", name: s.units}, meta | {"stream": name})
        written.append(p)
    ev = events_table(run)
    p = out / f"{stem}.events.{'csv' if fmt == 'csv' else 'parquet'}"
    if fmt == "csv":
        ev.rename(columns={"time": "time (s)"}).to_csv(p, index=False)
    else:
        _write_parquet(ev, p, {"time": "s"}, meta | {"table": "events"})
    written.append(p)
    if run.results:
        rows = pd.DataFrame(results_table(run.results))
        p = out / f"{stem}.results.{'csv' if fmt == 'csv' else 'parquet'}"
        if fmt == "csv":
            rows.to_csv(p, index=False)
        else:
            units = run.results.get("units") if isinstance(run.results.get("units"), dict) else {}
            plain = {c: c.split(" (")[0] for c in rows.columns}
            rows = rows.rename(columns=plain).astype({"row": str})
            for c in rows.columns:
                if rows[c].dtype == object and c != "row":
                    rows[c] = rows[c].map(lambda x: x if isinstance(x, (int, float)) or x is None
                                          else str(x))
                    try:
                        rows[c] = rows[c].astype(float)
                    except (TypeError, ValueError):
                        rows[c] = rows[c].astype(str)
            _write_parquet(rows, p, {c: unit_of(c, units) for c in rows.columns},
                           meta | {"table": "results"})
        written.append(p)
        written += _export_item_tables(run, out / f"{stem}.results", fmt, meta)
    meta["streams"] = {n: {"units": s.units, "samples": len(s.time)} for n, s in run.streams.items()}
    meta["events"] = len(run.events)
    p = out / f"{stem}.metadata.json"
    p.write_text(json.dumps(meta, indent=2, default=str))
    written.append(p)
    return written
