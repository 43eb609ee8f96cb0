"""Per-cycle liquid from a pull-off run's side-camera frames, and the meniscus model per cycle
from those measured inputs (Lambert 2010 sec. 5.2.1 and 5.4: the bridge filmed from the
side; sec. 4.2.3: the non-pinned sphere/plane meniscus at contact gives the pull-off force;
sec. 6.2.4: the receding angles hold while the gap opens).

Frames (the protocol's ``frame`` events, phase ``contact`` or ``retract``) are measured by
analysis.image.measure in bridge mode. Per cycle:

- volume: the mean over the cycle's valid frames; its std combines the frames' spread and each
  frame's own volume std (a single frame's uncertainty, not the mean's: the evaporation during
  the cycle is part of it);
- receding angles (top = gripper, bottom = component): from the retract frames, the left and
  right contacts of each; the std is that of a single value (spread with the fits' own std),
  since the fits' systematic errors do not average out over the two sides; advancing angles
  from the contact frame, reported beside them;
- the model's pull-off force: analysis.nonpinned at solid contact for that volume and those
  receding angles; its std propagated from the volume and angle stds by forward differences
  through the model (independent inputs, first order).

A cycle without a valid frame falls back on the sample's volume and receding angles
(``inputs`` says which per cycle, ``input_flags`` why). The pixel size is the camera's recorded
identity's (in a file without identities, its bench file's: ``camera_pixel_size``). The dry
reference frame is recorded before dispensing but is not used for the measurement: the top
solid moves with the gap, so the reference's faces are not those of the frames; each frame's
faces are found in its own columns outside the liquid (the solids are wider than the bridge).
"""
from __future__ import annotations

import copy
import functools
import hashlib
import math

import numpy as np

from . import nonpinned
from .budget import combine, component, has_identities, pixel_size_scale, relative, sample_input
from .errors import ModelError
from .events import EventKind
from .liquids import liquid as find_liquid
from .model_cache import disk_memo

REFERENCE_NOTE = ("recorded, not used: the top solid moves with the gap, so the frames' faces are "
                  "found in each frame's own columns outside the liquid")


def _frame_events(run) -> list:
    kinds = (str(EventKind.REFERENCE_FRAME), str(EventKind.FRAME))
    return sorted((e for e in run.events if e.kind in kinds), key=lambda e: e.time)


def _match(times: np.ndarray, events: list) -> list[tuple[int, object]]:
    """(frame index, event) pairs: each frame is recorded just before its event, so in order
    when the counts agree, else each event takes the last frame at or before it."""
    if len(times) == len(events):
        return list(enumerate(events))
    out = []
    for e in events:
        i = int(np.searchsorted(times, e.time, side="right")) - 1
        if i >= 0:
            out.append((i, e))
    return out


def measure_frames(run) -> dict[int, list[dict]]:
    """Per cycle, the image measurement of each of its frames (with ``phase`` and ``travel``);
    empty when the run holds no frames."""
    from .runfile import NoFrames, read_frames

    try:
        frames, times, _ = read_frames(run.path, "camera")
    except NoFrames:
        return {}
    events = _frame_events(run)
    size, _where = camera_pixel_size(run)
    out: dict[int, list[dict]] = {}
    for i, e in _match(np.asarray(times), events):
        if e.kind != str(EventKind.FRAME) or e.cycle < 0:
            continue
        m = _measured(frames[i], size)
        m.update(phase=e.detail, travel=e.value, time=float(times[i]), pixel_size=size)
        out.setdefault(e.cycle, []).append(m)
    return out


def camera_pixel_size(run) -> tuple[float | None, str]:
    """(pixel size in m, where it comes from) of the camera behind the ``camera`` role: the
    identity the run recorded as its instruments opened ("identity"); in a file without
    identities (an older writer that died before the end of its run) the bench file's
    ``pixel_size`` ("bench file"); (None, "none") when neither gives one."""
    from .budget import bench_quantity, instrument_figures

    cam, where = instrument_figures(run, "camera")
    size = bench_quantity(cam, "pixel_size", "m") if where == "bench file" else cam.get("pixel_size")
    if isinstance(size, (int, float)) and not isinstance(size, bool) and math.isfinite(size) and size > 0:
        return float(size), where
    return None, "none"


#: the bridge measurements of frames already measured by this process, by the frame's bytes
#: and pixel size: a pure function of both (analysis.image.measure), a second or so for a
#: run's frames, which a reanalysis (capillab analyze, a campaign's) reads again unchanged
_MEASURED: dict[tuple, dict] = {}


def _measured(frame: np.ndarray, pixel_size) -> dict:
    """``measure(frame, None, mode="bridge", pixel_size=pixel_size)``, a fresh copy each call."""
    from .image.measure import measure

    frame = np.ascontiguousarray(frame)
    key = (frame.shape, frame.dtype.str, hashlib.sha256(frame.tobytes()).hexdigest(), repr(pixel_size))
    if key not in _MEASURED:
        if len(_MEASURED) >= 256:
            _MEASURED.pop(next(iter(_MEASURED)))
        _MEASURED[key] = measure(frame, None, mode="bridge", pixel_size=pixel_size)
    return copy.deepcopy(_MEASURED[key])


def _angle(rows: list[dict], face: str) -> tuple[float, float]:
    vals, stds = [], []
    for r in rows:
        for side in ("left", "right"):
            k = f"contact_angle_{face}_{side}"
            if k in r and math.isfinite(r[k]):
                vals.append(r[k])
                s = r.get(k + "_std", math.nan)
                if math.isfinite(s):
                    stds.append(s)
    if not vals:
        return math.nan, math.nan
    spread = float(np.var(vals, ddof=1)) if len(vals) > 1 else 0.0
    own = float(np.mean(np.square(stds))) if stds else 0.0
    return float(np.mean(vals)), math.sqrt(spread + own)


def cycle_liquid(rows: list[dict]) -> dict:
    """Volume and angles of one cycle from its frames' measurements (NaN where none is valid)."""
    good = [r for r in rows if r.get("valid")]
    out = {"frames": len(rows), "valid_frames": len(good)}
    if good:
        v = np.array([r["volume"] for r in good])
        own = np.array([r.get("volume_std", 0.0) for r in good])
        spread = float(np.var(v, ddof=1)) if len(v) > 1 else 0.0
        out["volume"], out["volume_std"] = float(v.mean()), math.sqrt(spread + float(np.mean(own ** 2)))
    else:
        out["volume"] = out["volume_std"] = math.nan
    receding = [r for r in good if r["phase"] == "retract"]
    advancing = [r for r in good if r["phase"] == "contact"]
    for face in ("top", "bottom"):
        out[f"receding_angle_{face}"], out[f"receding_angle_{face}_std"] = _angle(receding, face)
        out[f"advancing_angle_{face}"], out[f"advancing_angle_{face}_std"] = _angle(advancing, face)
    return out


def model_force(radius: float, volume: float, gamma: float, theta_top_deg: float,
                theta_bottom_deg: float) -> float:
    """The non-pinned sphere/plane meniscus's pull at solid contact (N, positive attractive)."""
    return _model_force(float(radius), float(volume), float(gamma), float(theta_top_deg), float(theta_bottom_deg))


@functools.lru_cache(maxsize=256)
@disk_memo("pull-off-frames", ("capillab.analysis.pulloff_frames", "capillab.analysis.nonpinned"))
def _model_force(radius: float, volume: float, gamma: float, theta_top_deg: float, theta_bottom_deg: float) -> float:
    # a pure function of five numbers measured on a run's frames, some 30 ms a solve and six
    # solves a cycle: a reanalysis of the same run (capillab analyze, a report) finds them again
    sol = nonpinned.solve_meniscus(nonpinned.Sphere(radius), 0.0, volume, gamma,
                                   math.radians(theta_top_deg), math.radians(theta_bottom_deg))
    return float(-sol.force)


def model_with_uncertainty(radius: float, gamma: float, volume: float, volume_std: float,
                           theta_top: float, theta_top_std: float, theta_bottom: float,
                           theta_bottom_std: float) -> tuple[float, float]:
    """(F, std F): the model at the inputs, the std propagated by forward differences (each
    step the input's own std, at least 0.1 % of the volume or 0.05 deg)."""
    f, std, _budget = model_budget({"radius": (radius, 0.0, ""), "gamma": (gamma, 0.0, ""),
                                    "volume": (volume, volume_std, ""), "top": (theta_top, theta_top_std, ""),
                                    "bottom": (theta_bottom, theta_bottom_std, "")})
    return f, std


#: the budget's names of model_budget's inputs
_MODEL_INPUTS = {"radius": "gripper radius", "gamma": "surface tension", "volume": "liquid volume",
                 "top": "receding angle top", "bottom": "receding angle bottom"}


def model_budget(inputs: dict) -> tuple[float, float, list[dict]]:
    """(F, std, budget) of the per-cycle model: ``inputs`` {radius, gamma, volume, top, bottom:
    (value, std, source)} (angles in deg), each sensitivity by a forward difference (GUM 5.1.3,
    a numerical partial derivative; the step the input's std, at least 0.1 % of the value or
    0.05 deg) through the meniscus solver."""

    keys = ("radius", "volume", "gamma", "top", "bottom")
    x = {k: inputs[k][0] for k in keys}
    f0 = model_force(**_args(x))
    comps = []
    for k in keys:
        value, std, source = inputs[k]
        if not (math.isfinite(std) and std > 0):
            continue
        h = max(std, 0.05 if k in ("top", "bottom") else 1e-3 * abs(value))
        sens = (model_force(**_args({**x, k: value + h})) - f0) / h
        comps.append(component(_MODEL_INPUTS[k], "A" if source == "camera frames" else "B", value, std, sens,
                               source))
    std, budget = combine(comps)
    return f0, std, budget


def _args(x: dict) -> dict:
    return {"radius": x["radius"], "volume": x["volume"], "gamma": x["gamma"], "theta_top_deg": x["top"],
            "theta_bottom_deg": x["bottom"]}


def per_cycle(run, cycles: list[int], sample: dict) -> dict:
    """Per-cycle lists (aligned with ``cycles``) of the liquid measured on the frames and the
    model's pull-off force from them; the sample's values where a cycle has no valid frame."""
    rows_by_cycle = measure_frames(run)
    _size, size_from = camera_pixel_size(run)
    liq = find_liquid(sample["liquid"]) if sample.get("liquid") else None
    gamma = float(sample.get("surface_tension", liq.surface_tension if liq else math.nan))
    radius = float(sample.get("gripper_radius", math.nan))
    s_volume = float(sample.get("volume", math.nan))
    s_top = float(sample.get("theta_gripper_receding_deg", sample.get("theta_gripper_deg", math.nan)))
    s_bottom = float(sample.get("theta_component_receding_deg", sample.get("theta_component_deg", math.nan)))
    keys = ("volume", "volume_std", "receding_angle_top", "receding_angle_top_std", "receding_angle_bottom",
            "receding_angle_bottom_std", "advancing_angle_top", "advancing_angle_bottom")
    out: dict = {k: [] for k in keys}
    # the gripper's radius and the liquid's surface tension enter every cycle's model alike
    fixed = {"radius": sample_input(sample, "gripper_radius", "", radius, "radius"),
             "gamma": sample_input(sample, "surface_tension", "", gamma, "surface_tension")}
    out.update({"receding_angle_top_budget": [], "receding_angle_bottom_budget": [],
                "model_pull_off_force_per_cycle_budget": []})
    out.update({"volume_budget": [], "model_pull_off_force_per_cycle": [],
                "model_pull_off_force_per_cycle_std": [], "inputs": [],
                "image_frames": [], "image_valid_frames": []})
    flags, fallback = set(), set()      # the frames' own flags; inputs not measured on the frames
    for c in cycles:
        rows = rows_by_cycle.get(c, [])
        m = cycle_liquid(rows)
        if rows and not rows[0].get("pixel_size"):          # no scale: the volume is in px^3
            m["volume"] = m["volume_std"] = math.nan
            fallback.add("the camera has no pixel size" + (
                "" if has_identities(run) else " (the run file holds no instrument identities, its writer "
                "stopped before the end of the run, and its bench file gives none)")
                + ": the volume comes from the sample")
        elif rows and size_from == "bench file":
            fallback.add("the run file holds no instrument identities (its writer stopped before the end of "
                         "the run): the camera's pixel size is its bench file's")
        flags.update(f for r in rows if not r.get("valid") for f in r.get("flags", []))
        src = []
        budget = []
        if math.isfinite(m["volume"]):
            # the volume scales as the pixel size cubed: the scale's relative std, three times
            rel, rel_source = pixel_size_scale(run)
            budget = [component("frames (spread over the cycle's frames and each frame's edge fit)", "A",
                                m["volume"], m["volume_std"], 1.0, "scatter"),
                      relative("pixel size", "B", rel, m["volume"], rel_source,
                               value=float(rows[0]["pixel_size"]), power=3.0)]
            m["volume_std"], budget = combine(budget)
        where = {"volume": "camera frames", "top": "camera frames", "bottom": "camera frames"}
        if not math.isfinite(m["volume"]):
            # the sample's figure with its tolerance ([sample] volume_std, else the assumed one)
            tol = sample_input(sample, "volume", "", s_volume, "volume")
            m["volume"], m["volume_std"], where["volume"] = s_volume, tol.std, tol.source
            budget = [component("liquid volume (sample)", "B", s_volume, tol.std, 1.0, tol.source)]
            src.append("volume: sample")
            # a run with frames, of which this cycle's give no volume (numbered from 1, as the
            # summary's table and the engine's log number them)
            if rows_by_cycle:
                why = ("no camera frame" if not rows else "no valid camera frame" if not m["valid_frames"]
                       else "no pixel size for its frames")
                fallback.add(f"cycle {c + 1}: {why}: its volume is the sample's nominal {s_volume * 1e12:.4g} nL")
        for face, default, solid in (("top", s_top, "gripper"), ("bottom", s_bottom, "component")):
            key = f"theta_{solid}_receding_deg" if f"theta_{solid}_receding_deg" in sample else f"theta_{solid}_deg"
            if not math.isfinite(m[f"receding_angle_{face}"]):
                tol = sample_input(sample, key, "", default, "theta")
                m[f"receding_angle_{face}"], m[f"receding_angle_{face}_std"] = default, tol.std
                where[face] = tol.source
                src.append(f"receding angle {face}: sample")
        for k in keys:
            out[k].append(m[k])
        out["volume_budget"].append(budget)
        out["image_frames"].append(m["frames"])
        out["image_valid_frames"].append(m["valid_frames"])
        out["inputs"].append("camera" if not src else ("sample" if len(src) == 3 else "camera; " + ", ".join(src)))
        for face in ("top", "bottom"):
            out[f"receding_angle_{face}_budget"].append(combine([component(
                f"receding angle {face} ({where[face]})", "A" if where[face] == "camera frames" else "B",
                m[f"receding_angle_{face}"], m[f"receding_angle_{face}_std"], 1.0, where[face])])[1])
        try:
            f, fs, fb = model_budget({
                "radius": (radius, fixed["radius"].std, fixed["radius"].source),
                "gamma": (gamma, fixed["gamma"].std, fixed["gamma"].source),
                "volume": (m["volume"], m["volume_std"], where["volume"]),
                "top": (m["receding_angle_top"], m["receding_angle_top_std"], where["top"]),
                "bottom": (m["receding_angle_bottom"], m["receding_angle_bottom_std"], where["bottom"])})
        except (ModelError, ValueError, ArithmeticError) as exc:
            f, fs, fb = math.nan, math.nan, []
            flags.add(f"model: {exc}")
        out["model_pull_off_force_per_cycle"].append(float(f))
        out["model_pull_off_force_per_cycle_std"].append(float(fs))
        out["model_pull_off_force_per_cycle_budget"].append(fb)
    kinds = set(out["inputs"])
    out["model_inputs"] = ("camera" if kinds == {"camera"} else "sample" if kinds <= {"sample"}
                           else "camera+sample")
    if rows_by_cycle:
        out["image_reference"] = REFERENCE_NOTE
    if flags:
        out["image_flags"] = sorted(flags)
    if fallback:
        out["input_flags"] = sorted(fallback)
    return out


UNITS = {"volume": "m^3", "volume_std": "m^3", "receding_angle_top": "deg", "receding_angle_top_std": "deg",
         "receding_angle_bottom": "deg", "receding_angle_bottom_std": "deg", "advancing_angle_top": "deg",
         "advancing_angle_bottom": "deg", "model_pull_off_force_per_cycle": "N",
         "model_pull_off_force_per_cycle_std": "N"}
