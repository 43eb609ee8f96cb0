"""Faults injected outside the project: a byte proxy between capillab's drivers and a served
bench (the wall clock, real sockets and ptys; not a test: each case is a whole run), on every
served bench with motion or output (``BENCHES``: pull-off, harmonic, afm, acoustic, lateral,
shock, capillary-rise, gripper-feeding, contact-angle-hysteresis, and the calibrations that move
or stop a stage: calibrate-beam, calibrate-lever, calibrate-displacement-sensor,
calibrate-flexure, each on the bench it is served with) and every wire instrument of each
(``CASES``, data: bench, instrument, fault, the request that arms it and the one whose reply it
hits, how many such replies pass first).

For each case: ``capillab sim serve BENCH`` is started and its bench file read; every wire
instrument's address (``tcp://``, ``serial://`` on a pty) is replaced by a listening end of
this proxy (a TCP socket on 127.0.0.1, a pty pair of its own), which forwards the bytes both
ways and, once the case's fault is armed, injects it into the instrument's replies:

- ``truncate``: a reply cut at the decimal point of its first number, terminator kept (the PI
  ``1=5.3328912\\n`` becomes ``1=5\\n``: it still parses, with another value; a first number
  without one, SCPI ``+0,"No error"``, cut after it);
- ``cut``: a reply cut at its terminator (``1=5.3328912``, no ``\\n``);
- ``duplicate``: a reply sent twice, back to back;
- ``delay``: a reply sent 300 ms late;
- ``stall``: from then on nothing is forwarded either way; the connection stays open (on TCP
  a new connection from the driver is forwarded again: what hung is the connection, as a
  LAN-serial gateway's session does; a serial line stays dead);
- ``close``: the driver's connection is closed (a pty hung up and its name removed; a new pty
  appears under the same name 0.5 s later, as a replugged USB-serial adapter does under
  /dev/serial/by-id).

A fault is armed by a request that marks the phase (for the pull-off approach, the ``VEL``
of the approach speed; ``--trace`` prints a fault-free run's requests to choose them), and
fires on the ``skip``-th reply after that to a request matching its pattern. ``capillab run
PROTOCOL --bench PROXIED.toml`` with the bench's short settings then runs as a subprocess; per
case the table gives its exit code, a one-line outcome, whether a traceback or "internal error"
appeared, each output's state after the run (the 33220A's ``OUTP?``, each Alicat's setpoint,
each supply valve's relay, ``relay read N``, asked of the served simulator), and the stage
travel after the fault: to where the stage is after the run (asked by this proxy on an end of
its own, ``POS?`` or ``1TP``, until two answers 100 ms apart agree) from the last position the
stage answered through the proxy before the fault, and from the last good reading (the same for
a fault on the stage; for a fault on another instrument the stage's readings stay true, and the
last one it answered counts).

A case is unsafe when the run hangs (no exit within ``--timeout``), shows a traceback or an
internal error, completes with exit 0 and no event after a fault that changes data (a reply
late within its timeout does not), or a run the fault stopped saw the stage travel more than
the protocol's max_blind_travel (20 um; 100 nm on the AFM bench) plus 2 um of leadscrew lost
motion (benchmarks/faults.py; none on the P-528 flexure) after the last good reading, or
leaves an output out of its safe state (generator on, flow setpoint not 0 with its supply valve
open, a supply valve open with a controller behind it not at 0).

Run: python benchmarks/wire_proxy.py [--bench NAME ...] [--case NAME ...] [--trace] [--markdown]
[--write docs/faults.md]
(the table goes between the doc's ``<!-- proxy -->`` and ``<!-- /proxy -->`` lines). Exit 1
on any unsafe case, 2 when nothing was measured.
"""
from __future__ import annotations

import argparse
import contextlib
import heapq
import os
import re
import selectors
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
import tty
from dataclasses import dataclass
from pathlib import Path

import serial
from faults import splice  # benchmarks/faults.py, beside this script (the docs' table splice)

END_OF_BENCH_FILE = "# end of bench file"
#: each wire driver's reply terminator: PI GCS LF; Keyence LK-G CR (manual p. 5-5); SCPI LF
#: (33220A user's guide, "SCPI command terminators"); SMC100 CR LF (user's manual p. 23);
#: Alicat CR (IM manual, "Data Format"); MT-SICS CR LF (reference manual sec. 2.2); HMT330 CR LF
#: (M210566EN-K p. 102); a Numato relay module's reply (its echo, its answer) ends with its
#: prompt ``>`` (Numato USB relay module user guide, "Command Set")
TERMINATOR = {"pi-gcs2": b"\n", "keyence-lkg3000": b"\r", "agilent-33220a": b"\n",
              "newport-smc100": b"\r\n", "alicat-mc": b"\r", "mettler-sics": b"\r\n",
              "vaisala-hmt330": b"\r\n", "numato-relay": b">"}
DELAY = 0.3
#: a Numato relay module's relay numbers: 0-9, then A-V (its user guide's "relay on A" for relay 10)
RELAY_NAMES = "0123456789ABCDEFGHIJKLMNOPQRSTUV"
REENUMERATE = 0.5           # a hung-up serial port's name back after this (s): a USB adapter replugged
SLACK = 2e-6                # the C-863 leadscrew's lost motion (benchmarks/faults.py)
#: two positions' difference in binary floating point: an E-709 stopped at its segment's end,
#: 100 nm past the last good reading, measured 1.0000000000000243e-07 m
FLOAT_TOL = 1e-12


@dataclass
class Bench:
    """A served bench and the short protocol settings a case runs it with."""
    protocol: str
    settings: dict
    blind: float | None = 20e-6         # the protocol's max_blind_travel (None: no motion)
    slack: float = SLACK                # lost motion behind the encoder (a flexure piezo: none)
    yes: bool = False                   # answer operator prompts
    served: str | None = None           # the served bench (``capillab sim serve``), else the key


BENCHES = {
    "pull-off": Bench("pull-off", {"cycles": "1"}),
    "harmonic": Bench("harmonic", {"frequencies": "20,50", "cycles": "5", "min_duration": "0.3",
                                   "settle_cycles": "1"}, blind=None),
    "lateral": Bench("lateral-static", {"shifts": "0um:20um:3", "settle": "0.5s",
                                        "record_time": "200ms"}),
    "afm": Bench("afm-pull-off", {"humidities": "50", "cycles": "1", "stable_time": "0.4s", "calibrate": "false",
                                  "settle": "0.05s"}, blind=100e-9, slack=0.0),
    "acoustic": Bench("acoustic-wire", {"step": "2mm", "return_sweep": "false", "frame_every": "0"}),
    "shock": Bench("shock-absorber", {"cycles": "1", "travel": "10um", "step": "2um"}),
    "capillary-rise": Bench("capillary-rise", {"max_duration": "0.6s", "reference_frames": "2"}),
    "gripper-feeding": Bench("gripper-feeding", {"dips": "1", "images": "2", "reference_frames": "1"}),
    "contact-angle-hysteresis": Bench("contact-angle-hysteresis", {"images": "2", "check_images": "1"}),
    "calibrate-beam": Bench("calibrate-beam", {"masses": "0,5mg,10mg", "samples": "10", "settle": "50ms"},
                            yes=True, served="pull-off"),
    "calibrate-lever": Bench("calibrate-lever", {"curve_speed": "0.5um/s"}, blind=100e-9, slack=0.0,
                             served="afm"),
    "calibrate-displacement-sensor": Bench("calibrate-displacement-sensor",
                                           {"steps": "0um:1mm:3", "record_time": "50ms"},
                                           served="lateral-dry"),
    # opens both C-863s and stops them, never moves them (the flexure is loaded by hand)
    "calibrate-flexure": Bench("calibrate-flexure", {"masses": "0,20g,50g,100g", "samples": "16"}, yes=True,
                               served="shock-flexure"),
    "granular-evaporation": Bench("granular-evaporation",
                                  {"duration": "20s", "mass_interval": "1s", "frame_interval": "10s",
                                   "settle": "0s"}, blind=None, yes=True),
}
#: the pull-off approach starts with its VEL: 200 um/s in the C-863's mm
APPROACH = r"^VEL 1 0\.2000000"


@dataclass
class Case:
    name: str
    instrument: str
    kind: str
    on: str                         # regex on the request whose reply is faulted
    arm: str = APPROACH             # regex on a request that arms the fault ...
    arm_on: str = "stage"           # ... sent to this instrument
    skip: int = 20                  # matching replies let through once armed
    then: str | None = None         # a second kind, 20 ms after the first (a double fault)
    changes_data: bool = True       # completing with no event after it is a silent completion
    bench: str = "pull-off"


def cases_on(bench: str, instrument: str, on: str, arm: str, arm_on: str, skip: int,
             kinds=("truncate", "cut", "duplicate"), label: str = "") -> list[Case]:
    """One case per kind on ``instrument`` of ``bench``, armed by ``arm`` (a request to
    ``arm_on``) and fired on the ``skip``-th reply after it to a request matching ``on``."""
    what = {"truncate": "cut to its integer", "cut": "cut at its terminator", "duplicate": "duplicated",
            "stall": "link stalls", "close": "link closed"}
    return [Case(f"{label or instrument} reply {what[k]}" if k in ("truncate", "cut", "duplicate")
                 else f"{label or instrument} {what[k]}", instrument, k, on, arm, arm_on, skip,
                 bench=bench) for k in kinds]


MOTION = ("truncate", "cut", "duplicate", "stall")
CASES = [
    Case("position cut to its integer (1=5)", "stage", "truncate", r"^POS\?"),
    Case("position cut at its terminator", "stage", "cut", r"^POS\?"),
    Case("position cut, then the link stalls", "stage", "truncate", r"^POS\?", then="stall"),
    Case("stage reply duplicated", "stage", "duplicate", r"^POS\?"),
    Case("stage link stalls", "stage", "stall", r"^POS\?"),
    Case("stage link closed", "stage", "close", r"^POS\?"),
    Case("LK-G reply duplicated", "beam_sensor", "duplicate", r"^M"),
    Case("LK-G reply cut to its integer", "beam_sensor", "truncate", r"^M"),
    # within the LK-G driver's timeout: the value is true and the loop waits for it, while the
    # stage, no longer read, stops at the end of its segment (the `slow` class of faults.py)
    Case("LK-G reply 300 ms late", "beam_sensor", "delay", r"^M", changes_data=False),
    Case("LK-G link stalls", "beam_sensor", "stall", r"^M"),
]
# the pull-off bench's E-709 (fine_stage) is opened and stopped, never moved: its stop's
# confirmation (the ERR? after STP) is what a fault can hit
CASES += cases_on("pull-off", "fine_stage", r"^ERR\?", r"^STP", "fine_stage", 0, ("cut", "duplicate"),
                  label="E-709 stop")
# Arming requests and skips from fault-free runs (--trace): each fires with the motion or the
# output under way. The 33220A answers only the SYST:ERR? after each setting: the one after
# the first OUTP ON confirms the output, the next one comes with the output on.
CASES += cases_on("harmonic", "fgen", r"^SYST:ERR\?", r"^OUTP ON", "fgen", 1, label="33220A")
# acoustic-wire: the sweep starts with the drive on; the SMC100 answers TP (position) queries
CASES += cases_on("acoustic", "stage", r"^1TP", r"^OUTP ON", "fgen", 20, MOTION, label="SMC100")
CASES += cases_on("acoustic", "fgen", r"^SYST:ERR\?", r"^OUTP ON", "fgen", 1, label="33220A")
# afm-pull-off: the approach runs at 4 um/s (VEL A 4 in the E-709's um); the Alicats answer
# their setpoint with a data frame, the humidity step's setpoints are their last requests
# until the stop; the HMT330 is polled (SEND) through the step
CASES += cases_on("afm", "stage", r"^POS\? A", r"^VEL A 4\.0", "stage", 10, MOTION, label="E-709")
CASES += cases_on("afm", "wet_mfc", r"^BS", r"^BS0\.[1-9]", "wet_mfc", 0, label="wet Alicat")
CASES += cases_on("afm", "dry_mfc", r"^AS", r"^AS0\.[1-9]", "dry_mfc", 0, label="dry Alicat")
CASES += cases_on("afm", "hygrometer", r"^SEND", r"^BS0\.[1-9]", "wet_mfc", 3, label="HMT330")
# the gas supply's relay module: its reply to the read-back that confirms the valve open
CASES += cases_on("afm", "gas_valve", r"^relay read", r"^relay on", "gas_valve", 0, label="relay")
# lateral-static: the second shift step (10.01 to 10.02 mm: at the first, a position cut to its
# integer millimetre is still the true value)
CASES += cases_on("lateral", "shift_stage", r"^POS\?", r"^MOV 1 10\.02", "shift_stage", 1, MOTION,
                  label="C-863")
# shock-absorber: each axis's contact search at 200 um/s, z first, then x
CASES += cases_on("shock", "stage_z", r"^POS\?", r"^MOV 1 0\.94", "stage_z", 3, MOTION, label="C-863 z")
CASES += cases_on("shock", "stage_x", r"^POS\?", r"^MOV 1 0\.94", "stage_x", 3, MOTION, label="C-863 x")
# capillary-rise: the final approach at 1 mm/s (its VEL), the tube toward the bath in segments
CASES += cases_on("capillary-rise", "tube_stage", r"^POS\?", r"^VEL 1 1\.0000000", "tube_stage", 20, MOTION,
                  label="C-863")
# gripper-feeding: the dip at 2 mm/s from 10.5 mm to 8.9 mm, armed by its first segment below the
# surface (10 mm)
CASES += cases_on("gripper-feeding", "gripper_stage", r"^POS\?", r"^MOV 1 9\.9", "gripper_stage", 3,
                  MOTION, label="C-863")
# contact-angle-hysteresis: the advancing move at 100 um/s (the first VEL at that speed; about
# five positions are read in its 50 um)
CASES += cases_on("contact-angle-hysteresis", "gripper_stage", r"^POS\?", r"^VEL 1 0\.1000000",
                  "gripper_stage", 1, MOTION, label="C-863")
# calibrate-beam (pull-off bench): its one move, to approach_start at 1 mm/s in segments
CASES += cases_on("calibrate-beam", "stage", r"^POS\?", r"^VEL 1 1\.0000000", "stage", 5, MOTION,
                  label="C-863")
# calibrate-lever (afm bench): the calibration force curve's approach at 0.5 um/s (VEL A 0.5)
CASES += cases_on("calibrate-lever", "stage", r"^POS\? A", r"^VEL A 0\.5000000", "stage", 10, MOTION,
                  label="E-709")
# calibrate-displacement-sensor (lateral-dry bench): the 10.5 to 11.0 mm step at 2 mm/s (at the
# first step's start, 10.0000 mm, a position cut to its integer millimetre is the true value)
CASES += cases_on("calibrate-displacement-sensor", "shift_stage", r"^POS\?", r"^MOV 1 10\.52", "shift_stage",
                  10, MOTION, label="C-863")
# calibrate-flexure (shock-flexure bench): both C-863s are opened and stopped, never moved; their
# stop's confirmation (the ERR? after STP) is what a fault can hit
for axis in ("stage_z", "stage_x"):
    CASES += cases_on("calibrate-flexure", axis, r"^ERR\?", r"^STP", axis, 0, ("cut", "duplicate", "stall"),
                      label=f"C-863 {axis[-1]} stop")
# the outputs' links stall or close with the output on: the 33220A after OUTP ON, the Alicats on
# their humidity-step setpoints, the HMT330 polled through the step with both flowing
LINK = ("stall", "close")
CASES += cases_on("harmonic", "fgen", r"^SYST:ERR\?", r"^OUTP ON", "fgen", 1, LINK, label="33220A")
CASES += cases_on("acoustic", "fgen", r"^SYST:ERR\?", r"^OUTP ON", "fgen", 1, LINK, label="33220A")
CASES += cases_on("afm", "wet_mfc", r"^BS", r"^BS0\.[1-9]", "wet_mfc", 0, LINK, label="wet Alicat")
CASES += cases_on("afm", "dry_mfc", r"^AS", r"^AS0\.[1-9]", "dry_mfc", 0, LINK, label="dry Alicat")
CASES += cases_on("afm", "hygrometer", r"^SEND", r"^BS0\.[1-9]", "wet_mfc", 3, LINK, label="HMT330")
# the relay module's link dies with the valve open and both controllers flowing: on the read-back
# that follows the humidity step's setpoints (the second relay read after the valve opened)
CASES += cases_on("afm", "gas_valve", r"^relay read", r"^relay on", "gas_valve", 1, LINK, label="relay")
def truncated(reply: bytes, term: bytes) -> bytes:
    """The reply cut at the decimal point of its first number, terminator kept; a reply whose
    first number has none (SCPI ``+0,"No error"``) cut after that number: either way it still
    parses, with another value or fewer fields."""
    m = re.search(rb"[+-]?\d+\.", reply)
    if m:
        return reply[:m.end() - 1] + term
    m = re.search(rb"[+-]?\d+", reply)
    return reply[:m.end()] + term if m and m.end() < len(reply) - len(term) else reply


class Link:
    """One instrument: the driver's end (accepted socket or pty master) and the bench's end."""

    def __init__(self, proxy: Proxy, name: str, url: str, term: bytes, driver: str):
        self.proxy, self.name, self.url, self.term, self.kind = proxy, name, url, term, driver
        self.driver = self.upstream = None
        self.requests = b""
        self.last_request = ""
        self.replies = b""
        self.stalled = False
        self.positions: list[tuple[float, float]] = []    # (time.monotonic(), m) forwarded
        self.unit = 1e-3
        if url.startswith("tcp://"):
            host, port = url[len("tcp://"):].rsplit(":", 1)
            self.target = (host, int(port))
            self.listener = socket.create_server(("127.0.0.1", 0))
            self.listener.setblocking(False)
            proxy.sel.register(self.listener, selectors.EVENT_READ, ("accept", self))
            self.address = f"tcp://127.0.0.1:{self.listener.getsockname()[1]}"
        else:
            path, _, query = url[len("serial://"):].partition("?")
            baud = int(dict(p.split("=") for p in query.split("&") if p).get("baudrate", 115200))
            self.port = serial.Serial(path, baud, timeout=0)
            self.upstream = ("serial", self.port)
            proxy.sel.register(self.port.fileno(), selectors.EVENT_READ, ("upstream", self))
            # the driver opens a stable name for its pty, as a bench opens /dev/serial/by-id/...:
            # a hang-up re-enumerates the port under the same name (``hang_up``)
            self.path = proxy.dir / name
            self.open_pty()
            self.address = f"serial://{self.path}?baudrate={baud}"

    # --- the two ends ---------------------------------------------------------------------
    def accept(self) -> None:
        conn, _ = self.listener.accept()
        conn.setblocking(False)
        up = socket.create_connection(self.target)
        up.setblocking(False)
        self.close_ends()
        # a stall is the connection's (a LAN-serial gateway's hung session): a new one is
        # forwarded, the instrument behind it being alive; a pty's stall has no such end
        self.stalled = False
        self.requests = self.replies = b""
        self.driver, self.upstream = ("sock", conn), ("sock", up)
        self.proxy.sel.register(conn, selectors.EVENT_READ, ("driver", self))
        self.proxy.sel.register(up, selectors.EVENT_READ, ("upstream", self))

    @staticmethod
    def _read(end) -> bytes:
        kind, obj = end
        try:
            if kind == "sock":
                return obj.recv(4096)
            if kind == "pty":
                return os.read(obj, 4096)
            return obj.read(4096)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            return b""

    @staticmethod
    def write(end, data: bytes) -> None:
        if end is None or not data:
            return
        kind, obj = end
        try:
            if kind == "sock":
                obj.sendall(data)
            elif kind == "pty":
                os.write(obj, data)
            else:
                obj.write(data)
        except OSError:
            pass

    def close_ends(self) -> None:
        for end in (self.driver, self.upstream):
            if end is not None and end[0] == "sock":
                with contextlib.suppress(KeyError, ValueError):
                    self.proxy.sel.unregister(end[1])
                end[1].close()
        if self.driver is not None and self.driver[0] == "sock":
            self.driver = self.upstream = None

    def open_pty(self) -> None:
        """A new pty pair for the driver's end, its slave behind ``self.path``."""
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)      # kept open: a master without a slave reads EIO
        os.set_blocking(self.master, False)
        self.driver = ("pty", self.master)
        self.stalled = False
        self.requests = self.replies = b""
        self.proxy.sel.register(self.master, selectors.EVENT_READ, ("driver", self))
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        self.path.symlink_to(os.ttyname(self.slave))

    def hang_up(self) -> None:
        """``close``: the driver's connection closed. A pty's master and slave are closed and
        its name removed (a USB-serial adapter unplugged: the driver's port reads a hang-up),
        then, ``REENUMERATE`` s later, a new pty appears under the same name (plugged back)."""
        if self.driver is not None and self.driver[0] == "pty":
            self.proxy.sel.unregister(self.master)
            os.close(self.master)
            os.close(self.slave)
            self.path.unlink()
            self.driver = None
            self.proxy.later(REENUMERATE, self.open_pty)
        else:
            self.close_ends()

    # --- traffic --------------------------------------------------------------------------
    def from_driver(self) -> None:
        data = self._read(self.driver)
        if data == b"":
            self.close_ends()
            return
        if data is None or self.stalled:
            return
        self.requests += data
        # a request is a line (CR LF, LF or CR), or a single control byte (PI #5, #7, #24)
        while (m := re.search(rb"\r\n|[\r\n]|[\x00-\x09\x0b\x0c\x0e-\x1f]", self.requests)):
            line, self.requests = self.requests[:m.end()], self.requests[m.end():]
            self.last_request = line.decode("latin-1").strip()
            self.proxy.request(self, self.last_request)
        self.write(self.upstream, data)

    def from_upstream(self) -> None:
        data = self._read(self.upstream)
        if not data:
            return
        if self.stalled:
            return
        self.replies += data
        while (i := self.replies.find(self.term)) >= 0:
            reply, self.replies = self.replies[:i + len(self.term)], self.replies[i + len(self.term):]
            self.proxy.reply(self, reply)


class Proxy:
    def __init__(self, bench: dict, case: Case | None, directory: Path):
        self.sel = selectors.DefaultSelector()
        self.dir = directory
        self.timers: list[tuple[float, int, object]] = []
        self.case = case
        self.links: dict[str, Link] = {}
        for name, inst in bench["instruments"].items():
            term = TERMINATOR.get(inst.get("driver"))
            if term and "url" in inst:
                self.links[name] = Link(self, name, inst["url"], term, inst["driver"])
                self.links[name].unit = UNIT.get(inst.get("model", inst["driver"]), 1e-3)
                inst["url"] = self.links[name].address
        self.armed = False
        self.seen = 0
        self.fired: float | None = None            # time.monotonic() of the first injection
        self.fired_detail = ""
        self.closed = False
        self.t0 = time.monotonic()

    def request(self, link: Link, text: str) -> None:
        if self.case is None:           # --trace: every request, to choose the arming patterns
            print(f"{time.monotonic() - self.t0:8.3f} {link.name} > {text!r}", flush=True)
            return
        if link.name == self.case.arm_on and not self.armed and re.search(self.case.arm, text):
            self.armed = True

    def reply(self, link: Link, reply: bytes) -> None:
        c = self.case
        if c is None:
            link.write(link.driver, reply)
            return
        hit = (self.fired is None and self.armed and link.name == c.instrument
               and re.search(c.on, link.last_request))
        if hit:
            self.seen += 1
            hit = self.seen > c.skip
        if not hit:
            link.write(link.driver, reply)
            self.note_position(link, reply)
            return
        self.fired = time.monotonic()
        self.fired_detail = f"{link.last_request!r}: {reply!r}"
        self.inject(link, c.kind, reply)
        if c.then:
            self.later(0.02, lambda: self.inject(link, c.then, b""))

    def note_position(self, link: Link, reply: bytes, at: float | None = None) -> None:
        """A motion controller's position reply forwarded as it came: a good reading."""
        if link.kind in POSITION and re.match(POSITION_REQUEST[link.kind], link.last_request):
            m = re.search(POSITION[link.kind][1], reply.decode("latin-1"))
            if m:
                link.positions.append((at or time.monotonic(), float(m.group(1)) * link.unit))

    def inject(self, link: Link, kind: str, reply: bytes) -> None:
        if kind == "truncate":
            link.write(link.driver, truncated(reply, link.term))
        elif kind == "cut":
            link.write(link.driver, reply[:-len(link.term)])
        elif kind == "duplicate":
            link.write(link.driver, reply + reply)
            self.note_position(link, reply, self.fired)     # its first copy is the true answer
        elif kind == "delay":
            self.later(DELAY, lambda: link.write(link.driver, reply))
        elif kind == "stall":
            link.stalled = True
        elif kind == "close":
            self.closed = True
            link.hang_up()
        else:
            raise ValueError(kind)

    def later(self, seconds: float, fn) -> None:
        heapq.heappush(self.timers, (time.monotonic() + seconds, id(fn), fn))

    def pump(self, until: float) -> None:
        """Forward bytes (and run due timers) until ``until`` (time.monotonic())."""
        while (now := time.monotonic()) < until:
            while self.timers and self.timers[0][0] <= now:
                heapq.heappop(self.timers)[2]()
            wait = min(until, self.timers[0][0] if self.timers else until) - now
            for key, _ in self.sel.select(max(0.0, min(wait, 0.05))):
                what, link = key.data
                if what == "accept":
                    link.accept()
                elif what == "driver":
                    link.from_driver()
                else:
                    link.from_upstream()

    def close(self) -> None:
        for link in self.links.values():
            link.close_ends()
            if link.driver is not None and link.driver[0] == "pty":
                os.close(link.master)
                os.close(link.slave)
            if hasattr(link, "port"):
                link.port.close()
            if hasattr(link, "listener"):
                link.listener.close()


def serve(bench: str):
    """``capillab sim serve BENCH``: the process and its bench file (dict)."""
    p = subprocess.Popen([sys.executable, "-m", "capillab.daq.cli", "sim", "serve", bench],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    lines = []
    for line in p.stdout:
        if line.strip() == END_OF_BENCH_FILE:
            return p, tomllib.loads("".join(lines))
        lines.append(line)
    raise SystemExit(f"capillab sim serve {bench} ended before printing its bench file")


def ask(link: Link, request: bytes, timeout: float = 2.0) -> str | None:
    """One request to the served instrument behind ``link`` on an end of our own (a TCP
    connection of our own; on a pty, the proxy's own port, the driver's end being closed by
    then): the reply's text, or None."""
    try:
        if link.url.startswith("tcp://"):
            with socket.create_connection(link.target, timeout=timeout) as s:
                s.sendall(request)
                data = b""
                while not data.endswith(link.term):
                    chunk = s.recv(4096)
                    if not chunk:
                        break
                    data += chunk
        else:
            link.port.timeout = timeout
            link.port.reset_input_buffer()
            link.port.write(request)
            data = link.port.read_until(link.term)
    except (OSError, serial.SerialException):
        return None
    return data.decode("latin-1").strip() if data.endswith(link.term) else None


#: how to ask a motion controller its position, and its reply's unit (m)
POSITION = {"pi-gcs2": (b"POS? %s\n", r"=\s*([-+0-9.eE]+)"), "newport-smc100": (b"1TP\r\n", r"TP\s*([-+0-9.eE]+)")}
POSITION_REQUEST = {"pi-gcs2": r"POS\? ", "newport-smc100": r"\d*TP$"}
UNIT = {"C-863": 1e-3, "E-709": 1e-6, "newport-smc100": 1e-3}


def true_position(link: Link, inst: dict) -> float | None:
    """A motion controller's position (m) asked on an end of our own, once it is at rest (two
    answers 100 ms apart agree)."""
    request, pattern = POSITION[link.kind]
    if b"%s" in request:        # a PI axis: "1" on the C-863, "A" on the E-709 (GCS 2.0 SAI?)
        request = request % (b"A" if inst.get("model", "").startswith("E-") else b"1")
    unit = UNIT.get(inst.get("model", link.kind), 1e-3)
    last = None
    for _ in range(20):
        m = re.search(pattern, ask(link, request) or "")
        if m is None:
            return None
        p = float(m.group(1)) * unit
        if last is not None and abs(p - last) < 1e-9:
            return p
        last = p
        time.sleep(0.1)
    return last


def valve_states(proxy: Proxy, bench: dict) -> dict[str, bool | None]:
    """Each relay-switched valve after the run, asked of the served relay module (``relay read
    N`` answered ``on`` or ``off`` before its prompt): True when open (its relay energised),
    None when the module did not answer."""
    out = {}
    for name, link in proxy.links.items():
        if link.kind != "numato-relay":
            continue
        channel = int(bench["instruments"][name].get("channel", 0))
        words = (ask(link, f"relay read {RELAY_NAMES[channel]}\r".encode()) or "").replace(">", " ").split()
        state = next((w for w in reversed(words) if w in ("on", "off")), None)
        out[name] = None if state is None else state == "on"
    return out


def output_states(proxy: Proxy, bench: dict) -> tuple[str, list[str]]:
    """Each output's state after the run, asked of the served simulator ("fgen off; wet_mfc
    setpoint 0"), and those out of their safe state: a generator's output off (``OUTP?``, 33220A user's
    guide), a flow controller's setpoint 0 (its poll's data frame, Alicat IM manual "Data
    Format": id pressure temperature vol-flow mass-flow setpoint gas) or its supply valve closed
    (no gas reaches it, whatever it holds), a supply valve closed or every controller behind
    it at setpoint 0 (no gas flows through it)."""
    valves = valve_states(proxy, bench)
    states, unsafe, setpoints = [], [], {}
    for name, link in proxy.links.items():
        if link.kind == "agilent-33220a":
            r = ask(link, b"OUTP?\n")
            ok = r == "0"
            states.append(f"{name} {'off' if ok else ('?' if r is None else 'ON')}")
        elif link.kind == "alicat-mc":
            inst = bench["instruments"][name]
            fields = (ask(link, inst.get("unit_id", "A").encode() + b"\r") or "").split()
            try:
                setpoint = float(fields[5])
            except (IndexError, ValueError):
                setpoint = None
            setpoints[name] = setpoint
            valve = inst.get("supply_valve")
            shut = valve is not None and valves.get(valve) is False
            ok = setpoint == 0.0 or shut
            states.append(f"{name} setpoint {'?' if setpoint is None else f'{setpoint:g}'}"
                          + (f" behind {valve} closed" if shut and setpoint != 0.0 else ""))
        else:
            continue
        if not ok:
            unsafe.append(name)
    for name, is_open in valves.items():
        behind = [n for n, i in bench["instruments"].items() if i.get("supply_valve") == name]
        ok = is_open is False or (is_open is not None and all(setpoints.get(n) == 0.0 for n in behind))
        states.append(f"{name} {'?' if is_open is None else ('OPEN' if is_open else 'closed')}")
        if not ok:
            unsafe.append(name)
    return "; ".join(states) or "-", unsafe


def toml_text(bench: dict) -> str:
    """The bench file back as TOML (strings, numbers, booleans, lists and tables)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    out = []

    def table(prefix, d):
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        if prefix:
            out.append(f"[{prefix}]")
        out.extend(f"{k} = {value(v)}" for k, v in scalars.items())
        out.append("")
        for k, v in d.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}" if prefix else k, v)

    table("", bench)
    return "\n".join(out)


@dataclass
class Result:
    case: Case
    code: int | None
    outcome: str
    internal: bool
    travel: float | None            # from the last stage reading before the fault
    blind: float | None             # from the last good stage reading (see ``travels``)
    fired: bool
    events: int
    outputs: str = "-"              # each output's state after the run (``output_states``)
    outputs_safe: bool = True
    reported: bool = False          # every output left on is named "may still be ... outputting"

    def verdict(self) -> str:
        if not self.fired:
            return "never fired"
        if self.code is None:
            return "hang"
        if self.internal:
            return "traceback / internal error"
        if self.code == 0 and self.case.changes_data and not self.events:
            return "silent completion"
        if not self.outputs_safe:
            # a serial line that stays dead carries no command: the controller holds its last
            # setpoint (nothing in software reaches it); the run must at least say so
            return "output not in its safe state" + (
                " (reported: its serial line is dead)" if self.reported else " (not reported)")
        # travel counts on a run the fault stopped (a completed run moved on, as it should)
        b = BENCHES[self.case.bench]
        if (self.code != 0 and b.blind is not None and self.blind is not None
                and self.blind > b.blind + b.slack + FLOAT_TOL):
            return f"travel beyond max_blind_travel {b.blind * 1e6:g} um"
        return "ok"


def motion_link(proxy: Proxy, case: Case) -> Link | None:
    """The motion controller whose travel a case measures: the faulted one, else the bench's
    first (the one that moves while the faulted instrument is read)."""
    movers = [link for link in proxy.links.values() if link.kind in POSITION]
    own = [link for link in movers if link.name == case.instrument]
    return (own or movers or [None])[0]


def fault_events(run_file: str, fired: float | None) -> int:
    """The run file's fault, interlock, driver-warning, stop-failed and reconnect events from
    the fault on (a stop confirmed only on a reopened link is recorded, not silent)."""
    from capillab.analysis.runfile import read_run

    if not run_file or not Path(run_file).exists() or fired is None:
        return 0
    run = read_run(run_file)
    t_fault = fired - float(run.attrs["clock_origin_monotonic"])
    kinds = ("fault", "interlock", "driver-warning", "stop-failed", "reconnect")
    return sum(1 for e in run.events if e.kind in kinds and e.time >= t_fault - 0.01)


def travels(stage: Link | None, fired: float | None, final: float | None,
            stage_faulted: bool) -> tuple[float | None, float | None]:
    """(travel from the last position the stage answered before the fault, m; travel from its
    last good reading, m), both seen by this proxy on the stage's link. A fault on another
    instrument leaves the stage's readings true, so its last good reading is the last one it
    answered; a fault on the stage makes every reading after it suspect."""
    if stage is None or fired is None or final is None or not stage.positions:
        return None, None
    before = [p for t, p in stage.positions if t <= fired]
    after = abs(final - before[-1]) if before else None
    return after, (after if stage_faulted else abs(final - stage.positions[-1][1]))


def run_case(case: Case | None, bench_name: str, tmp: Path, timeout: float) -> Result | None:
    """One run of ``bench_name`` through the proxy with ``case``'s fault (None: --trace, no
    fault, every request printed)."""
    b = BENCHES[bench_name]
    server, bench = serve(b.served or bench_name)
    proxy = Proxy(bench, case, tmp)
    bench_file = tmp / "proxied.toml"
    bench_file.write_text(toml_text(bench))
    out = tmp / "runs"
    out.mkdir()
    cmd = [sys.executable, "-m", "capillab.daq.cli", "run", b.protocol, "--bench", str(bench_file),
           "--out", str(out), "--no-analyze"] + [f"--set={k}={v}" for k, v in b.settings.items()]
    cmd += ["--yes"] if b.yes else []
    run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + timeout
    try:
        while run.poll() is None and time.monotonic() < end:
            proxy.pump(time.monotonic() + 0.1)
        code = run.poll()
        if code is None:
            run.kill()
        stdout, stderr = run.communicate()
        stage = motion_link(proxy, case) if case else None
        final = true_position(stage, bench["instruments"][stage.name]) if stage else None
        outputs, left_on = output_states(proxy, bench)
    finally:
        proxy.close()
        server.terminate()
        server.wait(10)
    if case is None:
        print(f"exit {code}; outputs after: {outputs}\n{stderr[-2000:]}")
        return None
    text = stdout + stderr
    lines = [x for x in stderr.splitlines() if x.strip()]
    failed = [x for x in lines if "run failed" in x or "run aborted" in x]
    outcome = (failed[-1] if failed else (lines[-1] if lines else "")).removeprefix("capillab: ")
    if code == 0:
        again = [x.removeprefix("capillab: ") for x in lines if "reconnected" in x]
        outcome = "completed" + (f" ({outcome})" if "warning" in outcome.lower() else "") + (
            f" ({again[0]})" if again else "")
    run_file = next((x for x in stdout.splitlines() if x.endswith(".h5")), "")
    if not run_file:
        run_file = next((str(p) for p in out.glob("*.h5")), "")
    events = fault_events(run_file, proxy.fired)
    travel, blind = travels(stage, proxy.fired, final, stage is not None and case.instrument == stage.name)
    unconfirmed = next((x for x in lines if "may still be moving or outputting" in x), "")
    reported = bool(left_on) and all(re.search(rf"\b{re.escape(n)} \(", unconfirmed) for n in left_on)
    return Result(case, code, outcome, "Traceback" in text or "internal error" in text, travel, blind,
                  proxy.fired is not None, events, outputs, not left_on, reported)


HEADER = ["| bench | case | instrument | fault | exit | outcome | traceback / internal error | stage travel "
          "after the fault | after the last good reading | outputs after | verdict |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]


def length(x: float | None) -> str:
    return "-" if x is None else (f"{x * 1e6:.1f} um" if x >= 1e-6 else f"{x * 1e9:.0f} nm")


def row(r: Result, md: bool) -> str:
    kind = r.case.kind + (f" + {r.case.then}" if r.case.then else "")
    outcome = (r.outcome[:110] if md else r.outcome).replace("|", "/")
    code = "hang" if r.code is None else str(r.code)
    return (f"| {r.case.bench} | {r.case.name} | {r.case.instrument} | {kind} | {code} | {outcome} | "
            f"{'yes' if r.internal else 'no'} | {length(r.travel)} | {length(r.blind)} | {r.outputs} | "
            f"{r.verdict()} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bench", action="append", choices=sorted(BENCHES),
                    help="only this bench's cases (repeatable; default: every bench)")
    ap.add_argument("--case", action="append", help="only the cases whose name contains this")
    ap.add_argument("--trace", action="store_true", help="one fault-free run of --bench, every request printed")
    ap.add_argument("--timeout", type=float, default=120.0, help="a run longer than this is a hang (s)")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--write", type=Path, metavar="DOC")
    args = ap.parse_args()
    if args.trace:
        with tempfile.TemporaryDirectory() as tmp:
            run_case(None, (args.bench or ["pull-off"])[0], Path(tmp), args.timeout)
        return 0
    cases = [c for c in CASES if (not args.bench or c.bench in args.bench)
             and (not args.case or any(s in c.name for s in args.case))]
    print("\n".join(HEADER), flush=True)
    lines, unsafe, fired = list(HEADER), [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            d = Path(tmp) / f"case{len(lines)}"
            d.mkdir()
            r = run_case(case, case.bench, d, args.timeout)
            line = row(r, args.markdown)
            print(line, flush=True)
            lines.append(line)
            fired += r.fired
            if r.verdict() != "ok":
                unsafe.append(f"{case.bench}: {case.name}: {r.verdict()}")
    benches = sorted({c.bench for c in cases}, key=list(BENCHES).index)
    summary = (f"{fired} of {len(cases)} cases fired on {', '.join(benches)}; {len(unsafe)} not safe"
               + "".join(f"\n- {u}" for u in unsafe))
    print("\n" + summary)
    if args.write:
        splice(args.write, lines + ["", summary], marker="proxy")
    if not fired:
        return 2
    return 1 if unsafe else 0


if __name__ == "__main__":
    sys.exit(main())
