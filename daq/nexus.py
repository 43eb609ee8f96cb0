"""The NeXus view of a run file (NeXus base classes, https://manual.nexusformat.org), so strict
tools (nexusformat's ``nxvalidate``/``nxcheck``, pynxtools) accept it and silx, h5web and NeXpy
plot it by default. The raw layout of docs/run-file.md (``/streams``, ``/events``,
``/results``, ``/analyses``, ``/images``, root attributes) is capillab's own and stays where it
is, as plain HDF5 groups (NXroot allows NXentry groups only); ``/entry`` describes the run in
NeXus terms and links to the raw data:

- ``/entry`` (NXentry): ``title``, ``entry_identifier_uuid`` (the run's uid), ``start_time``,
  ``end_time``, ``duration``, ``program_name`` (with ``@version`` and ``@configuration``: the
  git commit), ``experiment_description`` (the protocol), ``collection_description`` (status
  and reason); no ``definition`` (capillab's layout is no NeXus application definition);
- ``/entry/sample`` (NXsample): the ``[sample]`` table, numbers with ``@units``;
- ``/entry/instrument`` (NXinstrument): one NXcollection per instrument with its identity
  (``*IDN?``, model, firmware) and its bench-file settings;
- ``/entry/parameters`` (NXparameters): the protocol settings with their units;
- ``/entry/user`` (NXuser): the operator;
- ``/entry/streams`` (NXcollection): a soft link per ``/streams/<name>`` (each an NXdata,
  ``@signal = "value"``, ``@axes = "time"``);
- ``/entry/results`` (NXcollection): soft links to the numeric ``/results`` datasets, and
  ``<name>_errors`` beside every ``<name>`` that has a ``<name>_std``;
- ``/entry/analysis_vNNN`` (NXprocess): each analysis version, its program, version, date,
  ``sequence_index`` N + 1 (NXprocess counts from 1) and, in ``notes`` (NXnote, JSON as
  NX_BINARY), its parameters and code identity;
- ``/entry/main`` (NXdata, the ``@default``): the protocol's headline relation as the protocol
  declares it (``Protocol.VIEWS.nexus_plot``: signal and axis, results keys or ``streams:<name>``),
  with ``<signal>_errors`` from ``<signal>_std``; the first stream against time when the
  protocol declares none or its results lack the keys.

``/entry`` is derived: it is rebuilt whenever results are written. Raw data is never modified;
an object that ``/entry`` links to carries the NeXus ``@target`` attribute (its own path), the
only thing added to it.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import math
import os
import tomllib

import h5py
import numpy as np

from capillab import __version__

from . import h5

RAW_GROUPS = ("streams", "results", "analyses", "images")


_text = h5.attr_text

#: the root attributes each of these /entry groups is made of, and nothing else
_SOURCES = {"sample": ("sample", "sample_units", "liquid"),
            "instrument": ("instruments", "bench_config", "simulated")}
#: (file, group) -> the fingerprint of its sources when this process last wrote it: a run's
#: entry is written when its file closes and again with its results moments later, and these
#: two groups (some 70 datasets, most of the cost of a rewrite) come out the same both times
_WRITTEN: dict[tuple[str, str], str] = {}


def _file_key(f: h5py.File) -> str:
    return f"{os.path.realpath(f.filename)}#{_text(f.attrs.get('uid', ''))}"


def _fingerprint(f: h5py.File, keys: tuple[str, ...]) -> str:
    return hashlib.sha256(json.dumps([_text(f.attrs.get(k, "")) for k in keys]).encode()).hexdigest()


def _keep_unchanged(f: h5py.File) -> dict[str, str]:
    """The groups of the present /entry that this process wrote from the same sources as now,
    moved aside (to the root, under temporary names) to be put back instead of written again:
    {part: temporary path}."""
    kept: dict[str, str] = {}
    if "entry" not in f:
        return kept
    for part, keys in _SOURCES.items():
        if f"entry/{part}" in f and _WRITTEN.get((_file_key(f), part)) == _fingerprint(f, keys):
            aside = f"_nexus_rewrite_{part}"
            if aside in f:
                del f[aside]
            f.move(f"entry/{part}", aside)
            kept[part] = aside
    return kept


def _json_attr(f: h5py.File, key: str, default=None):
    raw = f.attrs.get(key)
    if raw is None:
        return default
    try:
        return json.loads(_text(raw))
    except ValueError:
        return default


def mark_streams(f: h5py.File) -> None:
    """Each ``streams/<name>`` an NXdata; the raw groups themselves carry no NX_class (files of
    format <= 1.1 marked ``/streams`` and ``/results`` NXcollection, which NXroot refuses)."""
    for name in RAW_GROUPS:
        if name in f and isinstance(f.get(name, getlink=True), h5py.HardLink) \
                and "NX_class" in f[name].attrs:
            del f[name].attrs["NX_class"]
    if "streams" not in f:
        return
    for grp in h5.group(f, "streams").values():
        grp.attrs["NX_class"] = "NXdata"
        grp.attrs["signal"] = "value"
        grp.attrs["axes"] = "time"


def _plot_spec(protocol: str):
    """The protocol's declared default plot ``(signal, axis)`` or None."""
    try:
        import capillab.protocols as protocols

        return protocols.load(protocol).VIEWS.nexus_plot
    except (KeyError, ImportError):
        return None


def _numeric_list(value) -> np.ndarray | None:
    if isinstance(value, (list, tuple)) and len(value) > 1 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) or x is None for x in value):
        return np.array([np.nan if x is None else x for x in value], dtype=float)
    return None


def _curve(f: h5py.File, protocol: str, results: dict | None):
    """{title, signal, data, units, errors, axis, axis_data, axis_units, axis_errors} or None."""
    s = h5.group(f, "streams") if "streams" in f else None
    r = results or {}
    units = r.get("units")
    if not isinstance(units, dict):
        units = {}
    spec = _plot_spec(protocol)
    if spec:
        sig, ax = spec
        if sig.startswith("streams:") and ax.startswith("streams:"):
            sn, an = sig.split(":", 1)[1], ax.split(":", 1)[1]
            if s is not None and sn in s and an in s and h5.dataset(s, f"{sn}/time").shape[0] > 1 \
                    and h5.dataset(s, f"{an}/time").shape[0] > 1:
                tf, tp = h5.dataset(s, f"{sn}/time")[...], h5.dataset(s, f"{an}/time")[...]
                n = min(len(tf), h5.dataset(s, f"{sn}/value").shape[0])
                pos = np.interp(tf[:n], tp, h5.dataset(s, f"{an}/value")[: len(tp)])
                return {"title": f"{sn} against {an}", "signal": sn,
                        "data": h5py.SoftLink(f"/streams/{sn}/value"),
                        "units": _text(s[sn].attrs.get("units", "")), "errors": None,
                        "axis": an, "axis_data": pos, "axis_units": _text(s[an].attrs.get("units", "")),
                        "axis_errors": None}
        else:
            y, x = _numeric_list(r.get(sig)), _numeric_list(r.get(ax))
            if y is not None and x is not None and len(x) == len(y):
                ey, ex = _numeric_list(r.get(f"{sig}_std")), _numeric_list(r.get(f"{ax}_std"))
                return {"title": f"{sig} against {ax}", "signal": sig, "data": y,
                        "units": str(units.get(sig, "")),
                        "errors": ey if ey is not None and len(ey) == len(y) else None,
                        "axis": ax, "axis_data": x, "axis_units": str(units.get(ax, "")),
                        "axis_errors": ex if ex is not None and len(ex) == len(x) else None}
    for name in h5.names(s):
        grp = h5.group(f, f"streams/{name}")
        if h5.dataset(grp, "time").shape[0] > 1:
            return {"title": f"{name} against time", "signal": name,
                    "data": h5py.SoftLink(f"/streams/{name}/value"),
                    "units": _text(grp.attrs.get("units", "")), "errors": None, "axis": "time",
                    "axis_data": h5py.SoftLink(f"/streams/{name}/time"), "axis_units": "s",
                    "axis_errors": None}
    images = h5.group(f, "images") if "images" in f else None
    for name in h5.names(images):
        grp = h5.group(f, f"images/{name}")
        if "frames" in grp and h5.dataset(grp, "frames").shape[0] > 0:
            return {"title": f"{name} frames", "signal": "frames", "image": True,
                    "data": h5py.SoftLink(f"/images/{name}/frames"), "units": "", "errors": None,
                    "axis": "frame_time", "axis_data": h5py.SoftLink(f"/images/{name}/time"),
                    "axis_units": "s", "axis_errors": None}
    return None


def _put(g: h5py.Group, name: str, value, units: str = "") -> None:
    """A field from a JSON-like value: numbers (with units), text, lists; dicts as JSON text."""
    if value is None or name in g:
        return
    numeric = False
    if isinstance(value, bool):
        data = int(value)
    elif isinstance(value, (int, float)):
        data, numeric = value, True
    elif isinstance(value, str):
        data = value
    elif isinstance(value, (list, tuple)) and value and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
        data, numeric = np.asarray(value, dtype=float), True
    elif isinstance(value, (list, tuple)) and value and all(isinstance(x, str) for x in value):
        data = ", ".join(value)
    else:
        data = json.dumps(value, default=str)
    ds = g.create_dataset(name, data=data)
    if units and numeric:
        ds.attrs["units"] = units


def _iso(text: str) -> str | None:
    """An ISO 8601 date-time NeXus accepts (NX_DATE_TIME), or None."""
    try:
        return _dt.datetime.fromisoformat(text).isoformat()
    except (TypeError, ValueError):
        return None


def _entry_fields(f: h5py.File, entry: h5py.Group, protocol: str) -> None:
    entry["title"] = f"{protocol} run"
    uid = _text(f.attrs.get("uid", ""))
    if uid:
        entry["entry_identifier_uuid"] = uid
    for key in ("start_time", "end_time"):
        t = _iso(_text(f.attrs.get(key, "")))
        if t:
            entry[key] = t
    duration = f.attrs.get("duration")
    if isinstance(duration, (int, float, np.floating)) and math.isfinite(float(duration)):
        entry["duration"] = int(round(float(duration)))   # NX_INT; the root keeps the float
        entry["duration"].attrs["units"] = "s"
    entry["experiment_description"] = f"capillab protocol {protocol}"
    status, reason = _text(f.attrs.get("status", "")), _text(f.attrs.get("reason", ""))
    entry["collection_description"] = f"status {status}" + (f": {reason}" if reason else "")
    entry["program_name"] = "capillab"
    code = _json_attr(f, "software", {}) or {}
    entry["program_name"].attrs["version"] = str(code.get("capillab") or
                                                 _text(f.attrs.get("capillab_version", __version__)))
    if code.get("git_commit"):
        entry["program_name"].attrs["configuration"] = (
            f"git {code['git_commit']}" + (" (modified)" if code.get("git_dirty") else ""))


def _sample(f: h5py.File, entry: h5py.Group) -> None:
    sample = _json_attr(f, "sample", {}) or {}
    if not isinstance(sample, dict):
        return
    from capillab.analysis.runfile import SAMPLE_UNITS

    units = _json_attr(f, "sample_units", None)
    if not isinstance(units, dict):
        units = SAMPLE_UNITS
    g = entry.create_group("sample")
    g.attrs["NX_class"] = "NXsample"
    g["name"] = str(sample.get("name") or sample.get("liquid") or "sample")
    if sample.get("notes"):
        g["description"] = str(sample["notes"])
    for key, value in sample.items():
        if key in ("name", "notes"):
            continue
        _put(g, key, value, str(units.get(key, "")))
    liquid = _json_attr(f, "liquid", None)
    if isinstance(liquid, dict):
        c = g.create_group("liquid_properties")
        c.attrs["NX_class"] = "NXcollection"
        for key, value in liquid.items():
            _put(c, key, value)


def _instrument(f: h5py.File, entry: h5py.Group) -> None:
    ids = _json_attr(f, "instruments", {}) or {}
    try:
        bench = tomllib.loads(_text(f.attrs.get("bench_config", "")))
    except tomllib.TOMLDecodeError:
        bench = {}
    tables = bench.get("instruments")
    if not isinstance(tables, dict):
        tables = {}
    names = [str(n) for n in dict.fromkeys([*tables, *(ids if isinstance(ids, dict) else {})])]
    g = entry.create_group("instrument")
    g.attrs["NX_class"] = "NXinstrument"
    g["name"] = "capillab bench" + (" (simulated)" if _json_attr(f, "simulated", False) is True else "")
    roles = bench.get("roles")
    if not isinstance(roles, dict):
        roles = {}
    for name in names:
        c = g.create_group(_safe(name))
        c.attrs["NX_class"] = "NXcollection"
        ident = ids.get(name) if isinstance(ids, dict) else None
        if isinstance(ident, dict):
            for key, value in ident.items():
                _put(c, _safe(key), value)
        for key, value in (tables.get(name) or {}).items():
            if "password" in key.lower():
                continue
            # a setting named like an identity field keeps both ("offset_setting": a prefix
            # would make "setting_offset", a NeXus reserved suffix with no "setting" field)
            _put(c, _safe(key if key not in c else f"{key}_setting"), value)
        mine = [r for r, inst in roles.items() if inst == name]
        if mine and "roles" not in c:
            c["roles"] = ", ".join(mine)


def _safe(name: str) -> str:
    out = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in str(name))
    return out if out and not out[0].isdigit() else f"_{out}"


def _parameters(f: h5py.File, entry: h5py.Group) -> None:
    settings = _json_attr(f, "settings", None)
    if not isinstance(settings, dict) or not settings:
        return
    units = _json_attr(f, "settings_units", {}) or {}
    g = entry.create_group("parameters")
    g.attrs["NX_class"] = "NXparameters"
    for key, value in settings.items():
        _put(g, _safe(key), value, str(units.get(key, "")) if isinstance(units, dict) else "")


def _user(f: h5py.File, entry: h5py.Group) -> None:
    operator = _text(f.attrs.get("operator", ""))
    if operator:
        g = entry.create_group("user")
        g.attrs["NX_class"] = "NXuser"
        g["name"] = operator
        g["role"] = "operator"


#: NeXus reserved field-name suffixes (NXDL reference, "Rules for Naming": FOO_errors,
#: FOO_offset... describe a field FOO beside them)
RESERVED_SUFFIXES = ("_end", "_increment_set", "_errors", "_indices", "_mask", "_set", "_weights",
                     "_scaling_factor", "_offset")


def nx_field_name(name: str, siblings) -> str:
    """``name`` as a NeXus field beside ``siblings``: a name ending in a reserved suffix with no
    field it would describe (a result ``contact_offset`` with no ``contact``) gets ``_value``
    appended, so strict validators do not read it as an attribute of a missing field."""
    for suffix in RESERVED_SUFFIXES:
        if name.endswith(suffix) and name[: -len(suffix)] not in siblings:
            return f"{name}_value"
    return name


def _link(g: h5py.Group, name: str, target: str) -> None:
    """A soft link ``g/name`` to ``target``, the linked object carrying ``@target`` (the NeXus
    linking convention, NeXus manual, "Links": the attribute names the object's own path, so a
    reader can tell the original from the link). Only an attribute is added: values stay as
    recorded."""
    obj = g.file[target]
    if _text(obj.attrs.get("target")) != target:
        obj.attrs["target"] = target
    g[name] = h5py.SoftLink(target)


def _result_datasets(res: h5py.Group, prefix: str = "") -> list[str]:
    """The paths (below ``/results``) of its datasets, a nested result's subgroup included."""
    out = []
    for name, obj in res.items():
        if isinstance(obj, h5py.Dataset):
            out.append(prefix + name)
        elif isinstance(obj, h5py.Group):
            out += _result_datasets(obj, f"{prefix}{name}/")
    return out


def _links(f: h5py.File, entry: h5py.Group) -> None:
    if "streams" in f and len(streams := h5.group(f, "streams")):
        g = entry.create_group("streams")
        g.attrs["NX_class"] = "NXcollection"
        for name in h5.names(streams):
            _link(g, name, f"/streams/{name}")
    if "results" in f:
        res = h5.group(f, "results")
        g = entry.create_group("results")
        g.attrs["NX_class"] = "NXcollection"
        # a nested result (/results/evaporation/rate) as one field, its path's parts joined
        paths = _result_datasets(res)
        held = set(paths)
        fields = {_safe("_".join(p.split("/"))): p for p in paths}
        for name, path in fields.items():
            _link(g, nx_field_name(name, fields), f"/results/{path}")
        for name, path in fields.items():
            std, nx = f"{path}_std", nx_field_name(name, fields)
            if std in held and f"{nx}_errors" not in g \
                    and h5.dataset(res, std).shape == h5.dataset(res, path).shape:
                _link(g, f"{nx}_errors", f"/results/{std}")
    if "analyses" in f:
        for vname, v in h5.group(f, "analyses").items():
            p = entry.create_group(f"analysis_{vname}")
            p.attrs["NX_class"] = "NXprocess"
            p["program"] = "capillab"
            code = {}
            with contextlib.suppress(ValueError):
                code = json.loads(_text(v.attrs.get("software", "{}")))
            p["version"] = str(code.get("capillab") or _text(v.attrs.get("capillab_version", "")))
            # NXprocess counts its steps from 1: version N is step N + 1
            p["sequence_index"] = int(v.attrs.get("version", 0)) + 1
            created = _iso(_text(v.attrs.get("created", "")))
            if created:
                p["date"] = created
            note = p.create_group("notes")
            note.attrs["NX_class"] = "NXnote"
            note["type"] = "application/json"
            note["description"] = ("parameters, changes and code identity of analysis version "
                                   f"{int(v.attrs.get('version', 0))}; results in /analyses/{vname}")
            # NXnote/data is NX_BINARY: the JSON as bytes, its type in ``type``
            note["data"] = np.bytes_(json.dumps({"parameters": json.loads(_text(v.attrs.get("parameters", "{}"))),
                                       "changed": json.loads(_text(v.attrs.get("changed", "{}"))),
                                       "software": code}).encode())


def _default_plot(f: h5py.File, entry: h5py.Group, protocol: str, results: dict | None) -> None:
    curve = _curve(f, protocol, results)
    if curve is None:
        return
    d = entry.create_group("main")
    d.attrs["NX_class"] = "NXdata"
    sig, ax = curve["signal"], curve["axis"]
    if ax == sig:
        ax = f"{ax}_axis"
    d.attrs["signal"] = sig
    d.attrs["axes"] = [ax, ".", "."] if curve.get("image") else [ax]
    if curve.get("image"):
        d.attrs["interpretation"] = "image"
    d["title"] = curve["title"]          # NXdata/title is a field (silx reads it too)
    entry.attrs["default"] = "main"
    for name, data in ((sig, curve["data"]), (ax, curve["axis_data"])):
        if isinstance(data, h5py.SoftLink):
            _link(d, name, data.path)
        else:
            d[name] = data
    if not isinstance(curve["data"], h5py.SoftLink) and curve["units"]:
        d[sig].attrs["units"] = curve["units"]
    if not isinstance(curve["axis_data"], h5py.SoftLink) and curve["axis_units"]:
        d[ax].attrs["units"] = curve["axis_units"]
    for name, err, unit in ((sig, curve["errors"], curve["units"]),
                            (ax, curve["axis_errors"], curve["axis_units"])):
        if err is not None:
            d[f"{name}_errors"] = err
            if unit:
                d[f"{name}_errors"].attrs["units"] = unit


def write_default_plot(f: h5py.File, protocol: str, results: dict | None) -> None:
    """(Re)write ``/entry`` (the NeXus view) and the root's NXroot attributes and @default."""
    mark_streams(f)
    f.attrs["NX_class"] = "NXroot"
    f.attrs["default"] = "entry"
    f.attrs["file_name"] = _text(f.filename).rsplit("/", 1)[-1]
    f.attrs["file_time"] = _iso(_text(f.attrs.get("start_time", ""))) or \
        _dt.datetime.now(_dt.UTC).isoformat()
    f.attrs["file_update_time"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    f.attrs["creator"] = "capillab"
    f.attrs["creator_version"] = __version__
    f.attrs["HDF_version"] = h5py.version.hdf5_version
    kept = _keep_unchanged(f)
    try:
        if "entry" in f:
            del f["entry"]
        entry = f.create_group("entry")
        entry.attrs["NX_class"] = "NXentry"
        _entry_fields(f, entry, protocol)
        for part, write in (("sample", _sample), ("instrument", _instrument)):
            if part in kept:
                f.move(kept.pop(part), f"entry/{part}")
            else:
                write(f, entry)
            if part in entry:
                if len(_WRITTEN) > 512:
                    _WRITTEN.clear()
                _WRITTEN[(_file_key(f), part)] = _fingerprint(f, _SOURCES[part])
    finally:
        for aside in kept.values():        # not put back (a failed write): no stray group
            if aside in f:
                del f[aside]
    _parameters(f, entry)
    _user(f, entry)
    _links(f, entry)
    _default_plot(f, entry, protocol, results)
