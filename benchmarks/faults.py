"""The fault matrix with its figures (docs/faults.md).

Two parts, each a run of a protocol on its simulated bench (in-process, simulated clock, the
drivers' real bytes) with faults armed on one instrument (simulators/faults.py):

- the classic faults (drop, garble, delay, close, stall, NaN, out-of-range, slow) on every
  instrument of the pull-off and harmonic benches;
- the byte faults a proxy produces on a wire (truncated to a parseable value, cut at the
  terminator, duplicated, stale, and a double fault: a cut position followed by a stalled
  link) on every wire instrument of every bench with motion or output, at each phase of the
  pull-off (before the approach, mid-approach, mid-retract) and mid-motion elsewhere.

Per case: the outcome, the detection time (from the first fault firing to the run's first
fault event or driver warning, simulated seconds) and the stage travel after the fault (from the last position
recorded before it to where the platform ends, m), checked against the protocol's
``max_blind_travel``. A case is unsafe when it completes after a fault that changes data (not
a late reply within its timeout, not a lost camera frame), or travels further than that.

Run: python benchmarks/faults.py [--markdown] [--only wire|classic] [--bench NAME]
[--write docs/faults.md] (the table and its summary replace what lies between the doc's
``<!-- matrix -->`` and ``<!-- /matrix -->`` lines). Exits 1 when a case is unsafe, 2 when
nothing was measured.
"""
import argparse
import re
import sys
import tempfile
from pathlib import Path

from capillab.daq.fault_drill import drill
from capillab.daq.session import load_protocol

CLASSIC = ["drop", "garble", "delay", "close", "stall", "nan", "nan-repeat", "out-of-range", "slow"]
WIRE = ["truncate", "truncate-terminator", "duplicate", "stale", "double"]
PULL_OFF = {"cycles": "1"}
HARMONIC = {"frequencies": "20,50,100", "cycles": "5", "min_duration": "0.3", "settle_cycles": "1"}
#: (protocol, instrument, phase, fault time on the bench's clock, overrides, position replies)
CLASSIC_CASES = [("pull-off", "stage", "approach", "1.6s", PULL_OFF),
                 ("pull-off", "beam_sensor", "approach", "1.6s", PULL_OFF),
                 ("harmonic", "fgen", "sweep", "0.8s", HARMONIC),
                 ("harmonic", "daq", "sweep", "0.8s", HARMONIC),
                 ("harmonic", "camera", "a frequency's frame", "0.3s", HARMONIC)]
#: phase times from fault-free runs (the events' times on the simulated clock)
WIRE_CASES = [("pull-off", inst, phase, at, PULL_OFF)
              for inst in ("stage", "beam_sensor")
              for phase, at in (("before the approach", "0.5s"), ("approach", "1.6s"), ("retract", "6.0s"))] + [
    ("harmonic", "fgen", "sweep", "0.8s", HARMONIC),
    ("afm-pull-off", "stage", "approach", "1.9s", {}),
    ("afm-pull-off", "wet_mfc", "humidity step", "1.2s", {}),
    ("afm-pull-off", "dry_mfc", "humidity step", "1.2s", {}),
    ("afm-pull-off", "hygrometer", "humidity step", "1.2s", {}),
    # the gas supply valve's relay module, read back open with each humidity reading
    ("afm-pull-off", "gas_valve", "humidity step", "1.2s", {}),
    ("capillary-rise", "tube_stage", "approach", "3.95s", {}),
    ("shock-absorber", "stage_z", "axial approach", "0.2s", {}),
    ("shock-absorber", "stage_x", "radial approach", "3.2s", {}),
    # the second step (10.01 to 10.02 mm): at the first (from 10 mm) a position cut to its
    # integer millimetre is still the true value
    ("lateral-static", "shift_stage", "shift step", "5.40s", {}),
    ("contact-angle-hysteresis", "gripper_stage", "reference moves", "1.0s", {}),
    ("gripper-feeding", "gripper_stage", "dip", "1.0s", {}),
]
#: a link's read timeout by instrument kind (the drivers' defaults): a reply later than this
#: is stale when it arrives
TIMEOUT = {"stage": 0.5, "tube_stage": 0.5, "stage_z": 0.5, "stage_x": 0.5, "shift_stage": 0.5,
           "gripper_stage": 0.5, "hygrometer": 2.0}
STAGES = {"stage", "tube_stage", "stage_z", "stage_x", "shift_stage", "gripper_stage"}
#: faults after which completing is right: a late reply within its timeout; a lost or late
#: camera frame (the next one is used)
TOLERATED = {"slow", "camera:drop", "camera:delay"}


def spec(kind: str, inst: str, after: str):
    """The fault spec(s) of ``kind`` on ``inst`` from ``after`` (a stage's value faults hit its
    position replies, ``POS?``)."""
    on = f"{after}:POS" if inst in STAGES else after
    seconds = float(after.rstrip("s"))
    return {
        "nan-repeat": f"nan@after={after},repeat",
        "slow": f"slow@after={after},by=150ms",
        "truncate": f"truncate@after={on}",
        "truncate-terminator": f"truncate@after={on},keep=-1",
        "duplicate": f"duplicate@after={on}",
        "stale": f"delay@after={on},by={int(TIMEOUT.get(inst, 1.0) * 1e3) + 100}ms",
        "double": [f"truncate@after={on}", f"stall@after={seconds + 0.02:g}s"],
    }.get(kind, f"{kind}@after={after}")


def blind_of(protocol: str):
    setting = load_protocol(protocol).SETTINGS.get("max_blind_travel")
    return None if setting is None else setting.default


def verdict(d, kind: str, blind) -> str:
    """'ok', or why the case is unsafe."""
    if d.fired is None:
        return "never fired"
    if d.status == "completed" and kind not in TOLERATED and f"{d.instrument}:{kind}" not in TOLERATED:
        # completing is right only when a driver recovered and the run file says so
        return "silent completion" if d.noticed is None else "ok (recovered, recorded)"
    if "Traceback" in d.reason or "internal error" in d.reason:
        return "internal error"
    # travel counts on a run the fault stopped (a completed run moved on, as it should)
    # plus the slack of the platform behind its encoder: the C-863 leadscrew's 2 um of lost
    # motion (assumed, analysis/pulloff.py), never more than a tenth of the bound (a piezo
    # flexure stage has none)
    if d.status != "completed" and blind is not None and d.travel is not None and \
            d.travel > blind + min(2e-6, 0.1 * blind):
        return f"travel beyond max_blind_travel {blind * 1e6:g} um"
    return "ok"


def row(protocol, inst, phase, kind, d, blind, md) -> tuple[str, str]:
    det = "-" if d.detection is None else f"{d.detection * 1e3:.0f} ms"
    trav = "-" if d.travel is None else (f"{d.travel * 1e6:.1f} um" if d.travel >= 1e-6
                                         else f"{d.travel * 1e9:.0f} nm")
    reason = (d.reason.split(";")[0] if md else d.reason)[:100].replace("|", "/")
    v = verdict(d, kind, blind)
    return v, f"| {protocol} | {inst} | {phase} | {kind} | {d.status} | {det} | {trav} | {v} | {reason} |"


def cases(only: str | None):
    if only in (None, "classic"):
        for protocol, inst, phase, after, over in CLASSIC_CASES:
            for kind in CLASSIC:
                yield protocol, inst, phase, after, over, kind
    if only in (None, "wire"):
        for protocol, inst, phase, after, over in WIRE_CASES:
            for kind in WIRE:
                yield protocol, inst, phase, after, over, kind


HEADER = ["| protocol | instrument | phase | fault | outcome | detected after | stage travel after the fault "
          "| verdict | reason |", "|---|---|---|---|---|---|---|---|---|"]


def splice(doc: Path, lines: list[str], marker: str = "matrix") -> None:
    """Put ``lines`` between the doc's ``<!-- MARKER -->`` and ``<!-- /MARKER -->`` lines (the
    fault matrix's ``matrix``, benchmarks/wire_proxy.py's ``proxy``)."""
    text = doc.read_text()
    start, end = f"<!-- {marker} -->", f"<!-- /{marker} -->"
    block = start + "\n" + "\n".join(lines) + "\n" + end
    new, n = re.subn(re.escape(start) + ".*?" + re.escape(end), lambda _: block, text, flags=re.S)
    if n != 1:
        raise SystemExit(f"{doc}: no {start} ... {end} block")
    doc.write_text(new)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--markdown", action="store_true", help="short reasons, for docs/faults.md")
    ap.add_argument("--only", choices=("wire", "classic"))
    ap.add_argument("--bench", help="only this protocol's cases")
    ap.add_argument("--write", type=Path, metavar="DOC", help="splice the table into DOC (docs/faults.md)")
    args = ap.parse_args()
    lines = list(HEADER)
    print("\n".join(HEADER))
    measured, unsafe = 0, []
    with tempfile.TemporaryDirectory() as tmp:
        for protocol, inst, phase, after, over, kind in cases(args.only):
            if args.bench and protocol != args.bench:
                continue
            d = drill(protocol, inst, spec(kind, inst, after), over, tmp)
            v, line = row(protocol, inst, phase, kind, d, blind_of(protocol), args.markdown)
            print(line, flush=True)
            lines.append(line)
            measured += d.fired is not None
            if not v.startswith("ok"):
                unsafe.append(f"{protocol} {inst} {phase} {kind}: {v}")
    summary = f"{measured} cases fired; {len(unsafe)} not safe" + "".join(f"\n- {u}" for u in unsafe)
    print("\n" + summary)
    if args.write:
        splice(args.write, lines + ["", summary])
    if not measured:
        return 2
    return 1 if unsafe else 0


if __name__ == "__main__":
    sys.exit(main())
