"""``capillab image measure|calibrate``: the image pipeline on files, folders and videos."""
from __future__ import annotations

import math
import sys

from .errors import ConfigError
from .quantity_text import format_value
from .units import parse_quantity


def add_parser(sub) -> None:
    im = sub.add_parser("image", help="measure menisci on side-view images")
    isub = im.add_subparsers(dest="image_command", required=True, parser_class=sub._parser_class)
    m = isub.add_parser("measure", help="contact angles, gap and volume of a bridge or a sessile drop")
    m.add_argument("images", nargs="+")
    m.add_argument("--reference", help="dry reference image of the same view")
    m.add_argument("--scale", help="pixel size (m per pixel, or with units: 2um)")
    m.add_argument("--calibration", help="calibration file from 'capillab image calibrate --save'")
    m.add_argument("--mode", choices=["bridge", "sessile", "tube", "pendant", "slope"], default="bridge")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_measure)
    c = isub.add_parser("calibrate", help="pixel size from a slip-gauge image")
    c.add_argument("image")
    c.add_argument("--gauge", required=True, help="gauge thickness (1mm)")
    c.add_argument("--save", help="write the pixel size to this calibration file (TOML)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_calibrate)


def _pixel_size(args) -> tuple[float | None, float | None]:
    """(pixel size, its std): ``--scale`` (no std given), or a calibration file's ``[camera]``
    ``pixel_size`` and ``pixel_size_std`` (calibrate-camera writes both)."""
    if args.scale and args.calibration:
        raise ConfigError("give --scale or --calibration, not both")
    if args.scale:
        value = parse_quantity(args.scale, "m", "--scale")
        if not value > 0:
            raise ConfigError("--scale must be positive")
        return value, None
    if args.calibration:
        from .settings import load_toml

        cam = load_toml(args.calibration, "calibration file").get("camera", {})
        if "pixel_size" not in cam:
            raise ConfigError(f"calibration file {args.calibration}: no [camera] pixel_size")
        std = cam.get("pixel_size_std")
        return float(cam["pixel_size"]), float(std) if isinstance(std, (int, float)) and std > 0 else None
    return None, None


#: how a length-like result scales with the pixel size (its units' power of m)
_LENGTH_POWER = {"m": 1, "m^2": 2, "m^3": 3}


def with_scale_std(result: dict, size: float, size_std: float) -> dict:
    """The measurement's stds with the pixel size's own std added: a length in m^n goes as
    size^n, so its relative std gains n x (size_std / size), in quadrature with the image's
    (GUM 5.1.2, uncorrelated inputs)."""
    units = result.get("units") or {}
    rel = size_std / size
    for key, unit in units.items():
        power = _LENGTH_POWER.get(unit)
        std_key = f"{key}_std"
        value, std = result.get(key), result.get(std_key)
        if power and not key.endswith("_std") and isinstance(value, (int, float)) and isinstance(std, (int, float)):
            result[std_key] = math.hypot(std, power * abs(value) * rel)
    result["pixel_size_std"] = size_std
    result.setdefault("flags", []).append("the pixel size's std (calibration file) is in the lengths' stds")
    return result


def cmd_measure(args) -> int:
    from capillab.analysis.image import measure as m
    from capillab.analysis.image.io import ImageError, frames, read_image

    from .output import print_json

    size, size_std = _pixel_size(args)
    try:
        ref = read_image(args.reference) if args.reference else None
    except ImageError as exc:
        raise ConfigError(str(exc)) from None
    results = []
    code = 0
    for path in args.images:
        try:
            for label, frame in frames(path):
                try:
                    if args.mode == "slope":
                        r = _slope(frame, size)
                    else:
                        r = _tube(frame, size) if args.mode == "tube" else m.measure(frame, ref, mode=args.mode,
                                                                                     pixel_size=size)
                except ValueError as exc:
                    why = _one_line(exc)
                    r = {"valid": False, "flags": [why], "reason": why}
                if size and size_std and r.get("valid", True):
                    r = with_scale_std(r, size, size_std)
                r["image"] = label
                results.append(r)
        except ImageError as exc:
            print(f"capillab: {exc}", file=sys.stderr)
            code = 2
    if code == 0 and any(not r.get("valid") for r in results):
        code = 1
    if args.json:
        print_json(results[0] if len(results) == 1 else results)
    else:
        for r in results:
            if not r.get("valid"):
                print(f"{r['image']}: invalid ({'; '.join(r.get('flags', []))})")
                continue
            if r.get("mode") == "tube":
                print(f"{r['image']}: apex {r['apex_height_px']:.3f} px, "
                      f"contact line {r['contact_line_height_px']:.3f} px "
                      f"above the bath; angle {r['contact_angle']:.2f} +- {r['contact_angle_std']:.2f} deg"
                      + (f"; flags: {', '.join(r['flags'])}" if r["flags"] else ""))
                continue
            if r.get("mode") == "slope":
                print(f"{r['image']}: slope {r['angle']:.2f} +- {r['angle_std']:.2f} deg ({r['face']} face), "
                      f"crest x {r['crest_x_px']:.2f} px, toe x {r['toe_x_px']:.2f} px, area {r['area_px2']:.1f} px^2"
                      + (f"; flags: {', '.join(r['flags'])}" if r["flags"] else ""))
                continue
            if r.get("mode") == "pendant":
                print(f"{r['image']}: hanging drop h {format_value(r['height'], r['units']['height'])}, h/d "
                      f"{r['height_ratio']:.4f} +- {r['height_ratio_std']:.4f}; angle at the gripper left "
                      f"{r['contact_angle_left']:.2f}, right {r['contact_angle_right']:.2f} deg"
                      + (f"; flags: {', '.join(r['flags'])}" if r["flags"] else ""))
                continue
            keys = [k for k in r if k.startswith("contact_angle") and not k.endswith("_std")]
            angles = ", ".join(f"{k[14:]} {r[k]:.2f} +- {r[k + '_std']:.2f} deg" for k in keys)
            print(f"{r['image']}: gap {_q(r, 'gap')}, volume {_q(r, 'volume')} "
                  f"(left {_q(r, 'volume_left')}, right {_q(r, 'volume_right')}); {angles}"
                  + (f"; flags: {', '.join(r['flags'])}" if r["flags"] else ""))
    return code


def _q(r: dict, key: str) -> str:
    """A measured length or volume with its std, as people read it (``600.0 +- 0.4 um``)."""
    units = r["units"]
    unit = units.get(key, units["volume"] if key.startswith("volume") else "")
    return format_value(r[key], unit, r.get(f"{key}_std"))


def _tube(frame, pixel_size):
    from capillab.analysis.image.tube import measure_tube

    return measure_tube(frame, pixel_size)


def _slope(frame, pixel_size):
    from capillab.analysis.image.slope import measure_slope

    r = measure_slope(frame, pixel_size)
    r.pop("profile_px")
    return r


def _one_line(exc: Exception, limit: int = 200) -> str:
    """A readable reason: the first line of the message, never an array's repr."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text if len(text) <= limit else text[:limit - 3] + "..."


def cmd_calibrate(args) -> int:
    from capillab.analysis.image.io import ImageError, read_image
    from capillab.analysis.image.measure import calibrate_gauge

    from .output import print_json

    thickness = parse_quantity(args.gauge, "m", "--gauge")
    if not thickness > 0:
        raise ConfigError("--gauge must be positive")
    try:
        img = read_image(args.image)
    except ImageError as exc:
        raise ConfigError(str(exc)) from None
    try:
        r = calibrate_gauge(img, thickness)
    except ValueError as exc:
        print(f"capillab: {args.image}: {exc}", file=sys.stderr)
        return 1
    if args.save:
        with open(args.save, "w") as fh:
            fh.write(f"# from {args.image}, gauge {thickness!r} m\n[camera]\npixel_size = {r['pixel_size']!r}\n"
                     f"pixel_size_std = {r['pixel_size_std']!r}\n")
        r["calibration_file"] = args.save
    if args.json:
        print_json(r)
    else:
        print(f"pixel size {format_value(r['pixel_size'], 'm', r['pixel_size_std'])}/px "
              f"(gauge {r['thickness_px']:.3f} px thick, tilt {r['tilt']:.2f} deg)")
    return 0
