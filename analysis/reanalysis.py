"""Reanalysis of a recorded run with new parameters: settings (detection thresholds, fit
options) and sample values (contact angles, volume, liquid) override what was recorded, and
what the protocol derived from the streams while recording is derived again, by the entry point
its views declare (``VIEWS.redetect``: pull-off's phases by analysis.pulloff_detect)."""
from __future__ import annotations

import dataclasses
import json

from .pulloff_detect import detect
from .runfile import Event, Run

PHASES = {"approach", "jump-in", "contact", "retract", "rupture", "no-rupture", "retracted"}


def with_overrides(run: Run, settings: dict | None = None, sample: dict | None = None) -> tuple[Run, dict]:
    """A copy of ``run`` whose recorded settings and sample carry the overrides, and what
    changed ({key: [recorded, new]})."""
    attrs = dict(run.attrs)
    changed = {}
    for key, new in (("settings", settings), ("sample", sample)):
        if not new:
            continue
        old = run.meta(key, {}) or {}
        merged = {**old, **new}
        for k, v in new.items():
            if old.get(k) != v:
                changed[f"{key}.{k}"] = [old.get(k), v]
        attrs[key] = json.dumps(merged, default=float)
    return dataclasses.replace(run, attrs=attrs, events=list(run.events)), changed


def redetect_pulloff(run: Run) -> Run:
    """Replace the run's phase events with ones re-detected from its streams, with the
    thresholds of its (possibly overridden) settings."""
    s = run.streams
    if "force" not in s or "stage_position" not in s:
        return run
    settings = run.meta("settings", {}) or {}
    params = {k: float(settings[k]) for k in ("jump_in_force", "contact_force", "rupture_force")
              if k in settings}
    found = detect(s["force"].time, s["force"].value, s["stage_position"].time,
                   s["stage_position"].value, params)
    kept = [e for e in run.events if e.kind not in PHASES]
    new = [_event(d) for d in found]
    return dataclasses.replace(run, events=sorted(kept + new, key=lambda e: e.time))


def _event(d) -> Event:
    fields = {f.name for f in dataclasses.fields(Event)}
    values = {"time": d.time, "kind": d.kind, "cycle": d.cycle, "detail": d.detail,
              "value": d.value, "units": d.units}
    return Event(**{k: v for k, v in values.items() if k in fields})


def reanalyze(run: Run, protocol_cls, settings: dict | None = None, sample: dict | None = None,
              redetect: bool = True) -> tuple[dict, dict]:
    """(results, changed) of ``protocol_cls.analyze`` on the run with the overrides, after the
    protocol's ``VIEWS.redetect`` (when it declares one and ``redetect``)."""
    new, changed = with_overrides(run, settings, sample)
    again = protocol_cls.VIEWS.redetect
    if redetect and again is not None:
        new = again(new)
    return protocol_cls.analyze(new), changed
