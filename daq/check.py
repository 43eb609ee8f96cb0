"""``capillab check``: the operator's first command at a new bench. It checks the bench file
(strict configuration) and, with ``--connect``, opens every instrument, identifies it and takes
one reading of each capability. It moves nothing and switches no output on."""
from __future__ import annotations

import math

import numpy as np

from capillab.drivers.errors import InstrumentError
from capillab.drivers.interfaces import (
    Balance,
    BufferedInput,
    Camera,
    DisplacementSensor,
    FlowController,
    ForceSensor,
    HumiditySensor,
    Identified,
    Microphone,
    Positioner,
    Referenceable,
    Valve,
    Waveform,
    WaveformState,
)

from .bench import BenchConfig
from .instruments import Instruments


def _reading(value: float, units: str) -> dict:
    return {"value": float(np.ravel(value)[0]), "units": units}


def readings_of(inst, caps: tuple[type, ...]) -> dict:
    """One reading per capability the driver declares (``caps``), none of which moves or
    switches anything on."""
    out = {}
    if Positioner in caps:
        out["position"] = _reading(inst.position(), "m")
        if Referenceable in caps and not inst.referenced():
            # an incremental axis after power-up: the protocol references it before it moves
            out["referenced"] = _reading(0.0, "")
        else:
            out["on_target"] = _reading(float(inst.on_target()), "")
    if ForceSensor in caps:
        out["force"] = _reading(inst.read_force(), "N")
    elif DisplacementSensor in caps:
        out["displacement"] = _reading(inst.read(), "m")
    if Waveform in caps:
        out["output_on"] = _reading(float(inst.output_on()), "")
    if WaveformState in caps:
        out["frequency"] = _reading(inst.frequency(), "Hz")
        out["amplitude"] = _reading(inst.amplitude(), "Vpp")
    if Microphone in caps:
        out["pressure"] = _reading(inst.read_pressure(), "Pa")
    if BufferedInput in caps:
        values = inst.read()
        for i, v in enumerate(values):
            out[f"voltage_{i}"] = _reading(v, "V")
    if Camera in caps:
        frame = inst.grab()
        h, w = frame.image.shape[:2]
        out["frame_width"] = _reading(w, "px")
        out["frame_height"] = _reading(h, "px")
    if HumiditySensor in caps:
        rh, temperature = inst.read_humidity()
        out["humidity"] = _reading(rh, "1")
        out["temperature"] = _reading(temperature, "K")
    if FlowController in caps:
        out["flow"] = _reading(inst.flow(), "m^3/s")
    if Valve in caps:
        out["valve_open"] = _reading(float(inst.is_open()), "")
    if Balance in caps:
        out["mass"] = _reading(inst.read_mass().mass, "kg")
    for key, r in out.items():
        if not math.isfinite(r["value"]):
            raise InstrumentError("instrument", f"invalid reading {key} = {r['value']}")
    return out


def check_connect(bench: BenchConfig, in_process: dict | None = None) -> dict:
    """Open each instrument on its own, identify it, read it; every instrument is reported."""
    report = {}
    insts = Instruments(bench, in_process=in_process)
    try:
        for name in _dependency_order(bench):
            spec = bench.specs[name]
            entry = {"ok": False, "driver": spec.name, "identity": {}, "readings": {}, "warnings": [],
                     "error": ""}
            report[name] = entry
            cfg = bench.instruments[name]
            missing = [d for d in spec.depends_on if dict(cfg)[d] not in insts.by_name]
            if missing:
                entry["error"] = f"depends on {', '.join(dict(cfg)[d] for d in missing)}, which did not open"
                continue
            try:
                deps = {d: insts.by_name[dict(cfg)[d]] for d in spec.depends_on}
                inst = spec.build(cfg, name, deps, insts.env)
                insts.by_name[name] = inst
                entry["capabilities"] = [c.__name__ for c in spec.capabilities]
                if isinstance(inst, Identified):
                    entry["identity"] = inst.identity()
                entry["readings"] = readings_of(inst, spec.capabilities)
                entry["warnings"] = _compare(cfg, entry["identity"])
                entry["ok"] = True
            except (InstrumentError, ValueError, OSError) as exc:
                entry["error"] = str(exc)
            except Exception as exc:   # a driver bug is reported for this instrument, the rest go on
                entry["error"] = f"internal error: {type(exc).__name__}: {exc}"
    finally:
        insts.close()
    return {"instruments": report}


def _compare(cfg, identity: dict) -> list[str]:
    """What the instrument says against what the bench file says."""
    warnings = []
    for key in ("model", "axis", "display_unit", "load", "certificate"):
        want = dict(cfg).get(key)
        have = identity.get(key)
        if want is not None and have is not None and str(want) != str(have):
            warnings.append(f"{key}: the bench file says {want!r}, the instrument {have!r}")
    return warnings


def _dependency_order(bench: BenchConfig) -> list[str]:
    done: list[str] = []
    pending = list(bench.instruments)
    while pending:
        for name in list(pending):
            cfg, spec = bench.instruments[name], bench.specs[name]
            if all(dict(cfg)[d] in done for d in spec.depends_on):
                done.append(name)
                pending.remove(name)
                break
        else:
            done += pending
            break
    return done
