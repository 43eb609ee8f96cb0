"""Reanalysis of a recorded run with new parameters: settings (detection thresholds, fit
options) and sample values (contact angles, volume, liquid) override what was recorded, and
what the protocol derived from the streams while recording is derived again, by the entry point
its views declare (``VIEWS.redetect``: pull-off's phases by analysis.pulloff_detect)."""
from __future__ import annotations

import dataclasses
import json

from .pulloff_detect import check, detect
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
    args = (s["force"].time, s["force"].value, s["stage_position"].time, s["stage_position"].value)
    found = detect(*args, params)
    check(*args, found, params)          # a threshold that would change the method is an error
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
    protocol's ``VIEWS.redetect`` (when it declares one and ``redetect``). A setting outside
    the protocol's ``ANALYSIS_SETTINGS`` (an acquisition setting: the analysis does not take
    it) is a ValueError naming it, never a "changed" that changed nothing."""
    fixed = sorted(set(settings or {}) - set(protocol_cls.ANALYSIS_SETTINGS))
    if fixed:
        raise ValueError(f"settings.{fixed[0]}: not an analysis setting of {protocol_cls.NAME} "
                         f"(those are: {', '.join(sorted(protocol_cls.ANALYSIS_SETTINGS)) or 'none'})")
    new, changed = with_overrides(run, settings, sample)
    again = protocol_cls.VIEWS.redetect
    if redetect and again is not None:
        new = again(new)
    result = protocol_cls.analyze(new)
    notes = ignored_overrides(result, changed) if isinstance(result, dict) else []
    if notes:
        result["ignored_overrides"] = notes
    return result, changed


#: sample keys that a per-cycle model (pull-off's, from the camera) replaces by what a cycle's
#: frames measured, and the name the analysis gives that input ("volume: sample" in a cycle's
#: ``inputs`` says the sample's value was used there)
CAMERA_INPUTS = {"volume": "volume", "theta_gripper_receding_deg": "receding angle top",
                 "theta_gripper_deg": "receding angle top", "theta_component_receding_deg": "receding angle bottom",
                 "theta_component_deg": "receding angle bottom"}
#: the sample keys the sample's own model (model_pull_off_force) reads
SAMPLE_MODEL_INPUTS = {"volume", "theta_gripper_deg", "theta_component_deg"}


def ignored_overrides(result: dict, changed: dict) -> list[str]:
    """One line per sample override that the per-cycle model did not take (the camera measured
    that input in some cycle): which cycles, and which result uses the override instead."""
    inputs = result.get("inputs")
    if not isinstance(inputs, list):
        return []
    notes = []
    for key in changed:
        name = key.removeprefix("sample.")
        what = CAMERA_INPUTS.get(name)
        if not key.startswith("sample.") or what is None:
            continue
        cycles = [i + 1 for i, src in enumerate(inputs)
                  if str(src).startswith("camera") and f"{what}: sample" not in str(src)]
        if cycles:
            used = ("it enters the sample's model_pull_off_force only" if name in SAMPLE_MODEL_INPUTS
                    else "no result uses it")
            notes.append(f"--sample {name}: ignored by the per-cycle model in cycle(s) "
                         f"{', '.join(map(str, cycles))}, which take(s) the camera's {what}; {used}")
    return notes
