"""PI GCS 2.0 controllers: C-863 Mercury (M-126 stage) and E-709/E-712/E-727 (P-528 stage).

ASCII, LF-terminated; in multi-line replies every line but the last ends with " \\n"; set
commands are silent, so the driver asks ``ERR?`` after each one (reading clears it).
Single-byte commands: 0x05 (#5, bitmask of moving axes), 0x07 (#7, 0xB1 ready / 0xB0 busy),
0x18 (#24, stop all: sets error 10). Positions are in the controller's unit (mm on the C-863,
um on the E-7xx) and in metres at this driver's boundary.

Daisy chain (C-863 manual MS249E, section 8.3): the target address is required on every
line, single-character commands included, and every reply line starts ``0 <addr> ``.

Connections: the C-863 has USB and RS-232 (no TCP); the E-709/E-712/E-727 also have TCP
(port 50000). Every number in a reply is parsed strictly: NaN, inf or garbage is a
ProtocolError naming the instrument, the command and the reply (issue 11).
"""
from __future__ import annotations

import contextlib
import logging
import math
import re

from capillab import clock

from .errors import (
    NUMBER,
    CommandRejected,
    InstrumentError,
    InstrumentTimeout,
    LimitError,
    ProtocolError,
)
from .plausibility import FOLLOWING_ERROR, MotionEnvelope
from .transport import Transport

LF = b"\n"

#: the RS-232 rate of the C-863 (PIPython samples/connect_daisychain.py opens it at 115200)
DEFAULT_BAUDRATE = 115200

GCS_ERRORS = {
    0: "no error", 1: "parameter syntax error", 2: "unknown command",
    5: "move on unreferenced axis or with servo off", 7: "position out of limits",
    10: "controller was stopped by command", 15: "invalid axis identifier",
    17: "parameter out of range", 24: "incorrect number of parameters",
    27: "soft limit out of range", 54: "unknown parameter",
}

#: the servo update time parameter (PIPython pitools getservotime: SERVO_UPDATE_TIME)
SERVO_UPDATE_TIME = 0x0E000200

#: metres per controller position unit, by controller model (overridable by config)
UNIT_SCALE = {"C-863": 1e-3, "E-709": 1e-6, "E-712": 1e-6, "E-727": 1e-6}

#: read-only queries that may be repeated once after a timeout (never ERR?: reading clears it)
RETRYABLE = frozenset({"POS?", "ONT?", "MOV?", "SVO?", "FRF?", "TMN?", "TMX?", "NLM?", "PLM?",
                       "VEL?", "#5", "#7"})

#: what the public references leave open; each entry says what this driver does about it
log = logging.getLogger("capillab.drivers.pi_gcs")   # run events too (daq/engine.py)

ASSUMPTIONS = {
    "daisy_single_char": "on a daisy chain a single-character command is sent as "
                         "'<addr> <char>\\n' (MS249E 8.3 requires the address; the LF that ends "
                         "the line is assumed)",
    "daisy_multiline": "on a daisy chain the header '0 <addr> ' is required on the first reply "
                       "line and stripped from later lines when present (assumed)",
    "stop_error": "STP/#24 set error 10 (GCS reference); an ERR? of 0 after STP is also "
                  "accepted, the stop then counts as confirmed only when #5 reports no motion",
    "stop_settle": "an axis is given stop_settle (default 0.5 s) to come to rest after STP "
                   "before the stop counts as not confirmed (assumed)",
    "soft_limits": "NLM/PLM take effect at once, no SSL needed (PIPython: 'depending on the "
                   "controller ... activated with SSL'; assumed for C-863 and E-7xx)",
    "servo_cycle": "read with 'SPA? 1 0x0E000200' (PIPython getservotime); the value given "
                   "as servo_cycle in the bench file is used instead when set",
    "wave_start": "a SIN_P wave with start point 0 begins at its minimum (offset); the axis is "
                  "moved there before WGO (PIPython samples/advanced/wavegenerator_circle.py)",
    "baudrate": f"{DEFAULT_BAUDRATE} baud on RS-232 (PIPython samples/connect_daisychain.py)",
    "plausibility": "a POS? reply further from the last good one than the fastest commanded VEL "
                    "allows in the time between the two queries, plus following_error, is a "
                    "ProtocolError (drivers/plausibility.py, rule 1); so is one that went back "
                    "from the last good one, or past the target, by more than following_error "
                    "while a move from rest (or its extension the same way) is under way (rule "
                    "2), and one further than following_error from where the axis is known to "
                    "rest (on target: ONT? is assumed to mean within following_error of the "
                    "target, i.e. the controller's settling window is no wider; rule 3). Not "
                    "checked before the first VEL on a connection; after FRF, SVO or the wave "
                    "generator until the axis is next on target (the next reading is a "
                    "baseline); while braking (HLT, STP) only 'not back'; the direction not "
                    "after a reversal commanded on the way",
    "following_error": "by model, FOLLOWING_ERRORS: 5 um on the C-863 (an M-126 leadscrew stage "
                       "lags its profile by micrometres, encoder on the motor; assumed); 26 nm on "
                       "the E-709/E-712/E-727 driving a P-528 in closed loop on its capacitive "
                       "sensor, assumed from lag x speed + noise: a servo lag of 2 ms (a position "
                       "loop of 80 Hz bandwidth, 1/(2 pi 80 Hz); capacitive-sensor loops reach "
                       "1 kHz at most, piezosystem jena FAQ 'difference CAP - SG'; the simulated "
                       "P-528 lags 1 ms +- 20 %, simulators/bench.py PIEZO_LAG) times 10 um/s (the "
                       "fastest speed the lever protocols command, travel_speed), plus 6 nm of "
                       "sensor noise (capacitive: about 1 nm rms, under 6 nm peak to peak, nPoint "
                       "'Piezo stage sensor for closed-loop control'). Faster moves, or a settling "
                       "window (ONT?) wider than 26 nm, need a larger following_error in the bench file",
    "rest_window": "by model, REST_WINDOWS: at rest there is no lag, only the sensor's noise: "
                   "6 nm peak to peak on the P-528's capacitive sensor (as above); the C-863's "
                   "following_error (5 um). A reading further from the first one after a "
                   "confirmed stop (or an ONT? with no move commanded, a halt settled) is a "
                   "ProtocolError; rest_window in the bench file replaces it",
    "profile_lag": "by model, PROFILE_LAGS: 2 ms on the E-709/E-712/E-727 (the servo lag assumed "
                   "above), none on the C-863. A POS? reading more than following_error short "
                   "of a setpoint slewing at VEL from where the axis rested, since the ERR? "
                   "after the MOV was answered, less that lag, is a ProtocolError "
                   "(drivers/plausibility.py rule 4). Assumed: VEL sets the slew rate of the "
                   "closed-loop target (E-727 user manual E727T0005, 'Slew Rate Limitation', "
                   "VCO); with the limitation off the setpoint jumps, which only moves the axis "
                   "sooner. profile_lag = 0 in the bench file turns the rule off",
    "after_emergency_stop": "the controller accepts MOV after #24 (GCS: #24 only stops and sets "
                            "error 10); this driver refuses MOV, MVR, FRF and WGO from the #24 "
                            "until a stop() is confirmed, so a read that ends after the watchdog's "
                            "#24 cannot start the stage again",
}

#: the fastest closed-loop velocity of the stage a controller model usually drives, m/s, with
#: its source; a bench file's ``max_velocity`` replaces it (another stage on the controller)
MAX_VELOCITY = {
    "C-863": (25e-3, "the M-126.PD1's 25 mm/s (PI M-126 data sheet figure, not confirmed in public "
                     "material; max_velocity in the bench file overrides it)"),
}

#: the following-error allowance of the position plausibility check by controller model, m
#: (ASSUMPTIONS "following_error" gives the reasons): a DC-motor leadscrew stage lags its
#: profile by micrometres; a P-528 piezo stage in closed loop on its capacitive sensor by
#: nanometres: servo lag x speed + sensor noise = 2 ms x 10 um/s + 6 nm. 26 nm stays below
#: what a reply cut to its integer micrometre removes in all but 2.6 % of readings
#: (``A=100.0705702`` cut to ``A=100``: 71 nm, found with the byte proxy), and a cut it lets
#: pass leaves the reading within 26 nm of the truth. A bench file's following_error replaces it.
PIEZO_NOISE = 6e-9
PIEZO_FOLLOWING_ERROR = 2e-3 * 10e-6 + PIEZO_NOISE      # the lag is PIEZO_LAG below
FOLLOWING_ERRORS = {"C-863": FOLLOWING_ERROR, "E-709": PIEZO_FOLLOWING_ERROR,
                    "E-712": PIEZO_FOLLOWING_ERROR, "E-727": PIEZO_FOLLOWING_ERROR}
#: the rest window by controller model, m (ASSUMPTIONS "rest_window"): at rest only the
#: sensor's noise; a model not listed uses its following error
REST_WINDOWS = {"E-709": PIEZO_NOISE, "E-712": PIEZO_NOISE, "E-727": PIEZO_NOISE}
#: the servo lag behind a setpoint slewing at VEL, s, by controller model (ASSUMPTIONS
#: "profile_lag"; drivers/plausibility.py rule 4): a piezo controller's setpoint slews at VEL;
#: a model not listed (the C-863's trapezoid, its acceleration not read) has no progress rule
PIEZO_LAG = 2e-3
PROFILE_LAGS = {"E-709": PIEZO_LAG, "E-712": PIEZO_LAG, "E-727": PIEZO_LAG}

_FLOAT = NUMBER


def parse_float(text: str, instrument: str, command, reply) -> float:
    """A finite decimal number, or a ProtocolError naming instrument, command and reply."""
    s = text.strip()
    if _FLOAT.fullmatch(s):
        value = float(s)
        if math.isfinite(value):
            return value
    raise ProtocolError(instrument, f"reply {s!r} is not a finite number", command, reply)


def parse_flag(text: str, instrument: str, command, reply) -> bool:
    """``0`` or ``1``; anything else is a ProtocolError."""
    s = text.strip()
    if s not in ("0", "1"):
        raise ProtocolError(instrument, f"reply {s!r} is neither 0 nor 1", command, reply)
    return s == "1"


def parse_int(text: str, instrument: str, command, reply, base: int = 10) -> int:
    s = text.strip()
    if not s or not re.fullmatch(r"[+-]?[0-9]+" if base == 10 else r"[0-9A-Fa-f]+", s):
        raise ProtocolError(instrument, f"reply {s!r} is not an integer", command, reply)
    return int(s, base)


class PIGCS2:
    """A GCS 2.0 controller; ``axis`` is the axis this driver moves by default."""

    def __init__(self, transport: Transport, name: str = "pi", model: str = "C-863",
                 axis: str | None = None, address: int | None = None,
                 unit_scale: float | None = None, servo_cycle: float | None = None,
                 stop_settle: float = 0.5, following_error: float = FOLLOWING_ERROR,
                 rest_window: float | None = None, profile_lag: float | None = None):
        self.t = transport
        self.name = name
        self.model = model
        self.address = int(address) if address is not None else None
        self.scale = unit_scale if unit_scale is not None else UNIT_SCALE.get(model, 1e-3)
        self.stop_settle = stop_settle
        self._servo_cycle = servo_cycle
        self._limits: dict[str, tuple[float, float]] = {}
        self._soft: dict[str, tuple[float, float]] = {}
        self._clear_pending = False
        self.axis = axis or self.axes()[0]
        self.envelope = MotionEnvelope(name, following_error,   # the default axis's readings
                                       min(rest_window, following_error) if rest_window else None,
                                       profile_lag)
        self._velocity: float | None = None                      # the last VEL accepted
        self._waving = False                                     # the wave generator drives the axis
        self._estopped: float | None = None                      # clock time of a #24 not yet cleared

    # --- wire ---------------------------------------------------------------------------
    def _frame(self, cmd: str | bytes) -> bytes:
        """One line to send: ``<addr> `` first on a daisy chain; a single control byte
        goes alone on a direct link and as ``<addr> <byte>\\n`` on a chain."""
        body = cmd.encode("ascii") if isinstance(cmd, str) else cmd
        if len(body) == 1 and body[0] < 0x20:
            if self.address is None:
                return body
            return f"{self.address} ".encode() + body + LF
        prefix = f"{self.address} ".encode() if self.address is not None else b""
        return prefix + body + LF

    def _read_reply(self, raw: bytes) -> list[str]:
        lines = []
        head = f"0 {self.address} " if self.address is not None else None
        while True:
            line = self.t.read_until(LF)
            text = line.decode("latin-1")
            more = text.endswith(" \n")
            text = text[:-2] if more else text[:-1]
            if head is not None:
                if text.startswith(head):
                    text = text[len(head):]
                elif not lines:
                    raise ProtocolError(self.name, f"reply lacks the daisy-chain header {head!r}",
                                        raw, line)
            lines.append(text)
            if not more:
                return lines

    def _exchange(self, cmd: str | bytes, retry: bool) -> list[str]:
        raw = self._frame(cmd)
        self.t.check_quiet(raw)        # an unasked reply waiting is a fault, not the answer
        self.t.write(raw)
        try:
            return self._read_reply(raw)
        except InstrumentTimeout as exc:
            if not retry:
                raise
            log.warning("%s; asked once more", exc)    # recovered, but the operator is told
        self.t.flush()                 # a late first reply must not answer the second query
        self.t.write(raw)
        return self._read_reply(raw)

    def query(self, cmd: str) -> list[str]:
        """Send a query and return its reply lines; read-only queries in RETRYABLE are
        repeated once after a timeout."""
        return self._exchange(cmd, cmd.split(" ", 1)[0].upper() in RETRYABLE)

    def query_one(self, cmd: str) -> str:
        return self.query(cmd)[0]

    def error(self) -> int:
        """``ERR?``: the last error code (reading clears it; never repeated)."""
        lines = self._exchange("ERR?", retry=False)
        return parse_int(lines[0], self.name, self._frame("ERR?"), lines[0])

    def _clear_stop_error(self) -> None:
        """After #24 (whose error 10 nobody read) clear it before the next set command."""
        if self._clear_pending:
            self._clear_pending = False
            code = self.error()
            if code not in (0, 10):
                raise CommandRejected(self.name, f"error {code} pending after the emergency stop: "
                                      f"{GCS_ERRORS.get(code, 'controller error')}", b"ERR?",
                                      str(code), code=code)

    def send(self, cmd: str) -> None:
        """A set command, then ``ERR?``; a non-zero code raises CommandRejected."""
        self._clear_stop_error()
        raw = self._frame(cmd)
        self.t.check_quiet(raw)
        self.t.write(raw)
        code = self.error()
        if code:
            raise CommandRejected(self.name, f"error {code}: {GCS_ERRORS.get(code, 'controller error')}",
                                  raw, f"ERR?={code}".encode(), code=code)

    def _axis_values(self, cmd: str, axes=None) -> dict[str, str]:
        axes = [self.axis] if axes is None else [str(a) for a in axes]
        full = f"{cmd} {' '.join(axes)}"
        out = {}
        for line in self.query(full):
            if "=" not in line:
                raise ProtocolError(self.name, f"{cmd} reply line has no '='", full, line)
            key, value = line.split("=", 1)
            out[key.strip()] = value.strip()
        missing = [a for a in axes if a not in out]
        if missing:
            raise ProtocolError(self.name, f"{cmd} reply misses axes {missing}", full, "; ".join(out))
        return out

    def _one(self, cmd: str, axis=None) -> str:
        axis = self.axis if axis is None else str(axis)
        return self._axis_values(cmd, [axis])[axis]

    def _num(self, cmd: str, axis=None) -> float:
        axis = self.axis if axis is None else str(axis)
        text = self._one(cmd, axis)
        return parse_float(text, self.name, f"{cmd} {axis}", text)

    def _flag(self, cmd: str, axis=None) -> bool:
        axis = self.axis if axis is None else str(axis)
        text = self._one(cmd, axis)
        return parse_flag(text, self.name, f"{cmd} {axis}", text)

    # --- identification ---------------------------------------------------------------------
    def idn(self) -> str:
        return self.query_one("*IDN?")

    def axes(self) -> list[str]:
        """``SAI?``: the axis identifiers."""
        return [a.strip() for a in self.query("SAI?") if a.strip()]

    def syntax_version(self) -> str:
        return self.query_one("CSV?")

    def help(self) -> list[str]:
        return self.query("HLP?")

    def parameters(self) -> list[str]:
        return self.query("HPA?")

    def identity(self) -> dict:
        return {"instrument": self.name, "idn": self.idn(), "model": self.model, "axis": self.axis,
                "unit_scale": self.scale, "address": self.address}

    # --- servo and referencing ------------------------------------------------------------
    def servo(self, on: bool = True, axis=None) -> None:
        """``SVO``: servo on or off. In open loop a piezo creeps and a motor coasts, and on
        switching the controller takes the position as the target: nothing is known of the
        motion until the axis is next on target."""
        if axis is None or str(axis) == self.axis:
            self.envelope.reset()
        self.send(f"SVO {self.axis if axis is None else axis} {int(on)}")

    def servo_on(self, axis=None) -> bool:
        return self._flag("SVO?", axis)

    def reference(self, axis=None, wait: bool = True, timeout: float = 60.0) -> None:
        """``FRF``: reference move to the reference switch, then wait until ``FRF?`` is 1. The
        reference move's speed is the controller's own: the next position is a new baseline."""
        self._motion_allowed("FRF")
        self.envelope.reset()
        self.send(f"FRF {self.axis if axis is None else axis}")
        if wait:
            deadline = clock.now() + timeout
            while not self.referenced(axis):
                if clock.now() > deadline:
                    raise InstrumentTimeout(self.name, f"referencing not done after {timeout} s", b"FRF?")
                clock.sleep(0.02)

    def referenced(self, axis=None) -> bool:
        return self._flag("FRF?", axis)

    # --- limits ---------------------------------------------------------------------------
    def limits(self, axis=None) -> tuple[float, float]:
        """Travel range ``TMN?``/``TMX?`` in m (read once, then cached)."""
        axis = self.axis if axis is None else str(axis)
        if axis not in self._limits:
            lo = self._num("TMN?", axis) * self.scale
            hi = self._num("TMX?", axis) * self.scale
            if not lo < hi:
                raise ProtocolError(self.name, f"travel range TMN? {lo:.9g} m >= TMX? {hi:.9g} m",
                                    f"TMN?/TMX? {axis}", f"{lo / self.scale:g}/{hi / self.scale:g}")
            self._limits[axis] = (lo, hi)
        return self._limits[axis]

    def travel_limits(self, axis=None) -> tuple[float, float]:
        """Controller-side soft limits ``NLM?``/``PLM?`` in m, read from the controller."""
        axis = self.axis if axis is None else str(axis)
        lo = self._num("NLM?", axis) * self.scale
        hi = self._num("PLM?", axis) * self.scale
        self._soft[axis] = (lo, hi)
        return lo, hi

    def set_travel_limits(self, low: float, high: float, axis=None) -> None:
        """``NLM``/``PLM``: the controller refuses (error 7) any target outside [low, high] m.
        Used to clamp the axis to a run's approach limit; restore with the values that
        ``travel_limits()`` returned before. Checked against the travel range first; the two
        are sent in the order that never leaves NLM above PLM."""
        axis = self.axis if axis is None else str(axis)
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise LimitError(self.name, f"soft limits [{low!r}, {high!r}] m are not an interval",
                             f"NLM/PLM {axis}")
        lo, hi = self.limits(axis)
        if low < lo - 1e-12 or high > hi + 1e-12:
            raise LimitError(self.name, f"soft limits [{low:.9g}, {high:.9g}] m leave the travel "
                             f"range [{lo:.9g}, {hi:.9g}] m of axis {axis}", f"NLM/PLM {axis}")
        current = self._soft.get(axis) or self.travel_limits(axis)
        nlm = f"NLM {axis} {low / self.scale:.7f}"
        plm = f"PLM {axis} {high / self.scale:.7f}"
        order = (plm, nlm) if low >= current[1] else (nlm, plm)
        self._soft.pop(axis, None)          # unknown until both are accepted
        for cmd in order:
            self.send(cmd)
        self._soft[axis] = (low, high)

    def _allowed(self, axis: str) -> tuple[float, float]:
        lo, hi = self.limits(axis)
        if axis in self._soft:
            slo, shi = self._soft[axis]
            lo, hi = max(lo, slo), min(hi, shi)
        return lo, hi

    # --- motion ---------------------------------------------------------------------------
    def _motion_allowed(self, cmd: str) -> None:
        """After an emergency stop (#24) no motion is commanded until a confirmed ``stop``: the
        watchdog sends #24 from its own thread while the protocol may be blocked in a read, and
        whatever that read returns then (a retried ``POS?``, a good answer) must not start the
        stage again (the C-863 itself accepts a MOV after #24)."""
        if self._estopped is not None:
            raise InstrumentError(self.name, f"{cmd} refused: an emergency stop (#24) was sent "
                                  f"{clock.now() - self._estopped:.3f} s ago and no stop has been "
                                  "confirmed since", cmd)

    def move_to(self, position: float, axis=None) -> None:
        """``MOV``: absolute move to ``position`` (m), refused before sending if outside the
        travel range or the soft limits this driver set."""
        self._motion_allowed("MOV")
        axis = self.axis if axis is None else str(axis)
        lo, hi = self._allowed(axis)
        if not (lo - 1e-12 <= position <= hi + 1e-12):
            raise LimitError(self.name, f"target {position:.9g} m outside the soft limits "
                             f"[{lo:.9g}, {hi:.9g}] m of axis {axis}", f"MOV {axis} ...")
        if axis == self.axis:
            self.envelope.moving(position)
        self.send(f"MOV {axis} {position / self.scale:.7f}")
        if axis == self.axis:
            self.envelope.confirmed(clock.now())     # ERR? answered: the controller has the target

    def move_by(self, distance: float, axis=None) -> None:
        """``MVR``: relative move, checked against the limits from the current target."""
        self._motion_allowed("MVR")
        axis = self.axis if axis is None else str(axis)
        target = self.target(axis) + distance
        lo, hi = self._allowed(axis)
        if not (lo - 1e-12 <= target <= hi + 1e-12):
            raise LimitError(self.name, f"relative move to {target:.9g} m leaves the soft limits "
                             f"[{lo:.9g}, {hi:.9g}] m", f"MVR {axis} ...")
        if axis == self.axis:
            self.envelope.moving(target)
        self.send(f"MVR {axis} {distance / self.scale:.7f}")
        if axis == self.axis:
            self.envelope.confirmed(clock.now())

    def position(self, axis=None) -> float:
        """``POS?`` in m. On the default axis the reading is checked against the commanded
        motion since the last good one (drivers/plausibility.py): one that cannot be true is a
        ProtocolError naming the command and the reply, and is not remembered."""
        axis = self.axis if axis is None else str(axis)
        t_query = clock.now()
        text = self._one("POS?", axis)
        value = parse_float(text, self.name, f"POS? {axis}", text) * self.scale
        if axis != self.axis or self._waving:
            self.envelope.reset()
            return value
        return self.envelope.check(value, t_query, clock.now(), self._frame(f"POS? {axis}"), f"{axis}={text}")

    def target(self, axis=None) -> float:
        return self._num("MOV?", axis) * self.scale

    def on_target(self, axis=None) -> bool:
        on = self._flag("ONT?", axis)
        if on and (axis is None or str(axis) == self.axis):
            self.envelope.still(self._velocity, on_target=True)
        return on

    def wait_on_target(self, axis=None, timeout: float = 60.0, poll: float = 0.01) -> None:
        deadline = clock.now() + timeout
        while not self.on_target(axis):
            if clock.now() > deadline:
                raise InstrumentTimeout(self.name, f"axis not on target after {timeout} s", b"ONT?")
            clock.sleep(poll)

    def set_velocity(self, velocity: float, axis=None) -> None:
        if not (math.isfinite(velocity) and velocity > 0):
            raise LimitError(self.name, f"velocity {velocity!r} m/s must be positive", "VEL")
        self.send(f"VEL {self.axis if axis is None else axis} {velocity / self.scale:.7f}")
        if axis is None or str(axis) == self.axis:
            self._velocity = velocity
            self.envelope.commanded_velocity(velocity)

    def velocity(self, axis=None) -> float:
        return self._num("VEL?", axis) * self.scale

    def halt(self, axis=None) -> None:
        """``HLT``: decelerate the axis to a stop (sets error 10, which is read and cleared)."""
        self._clear_stop_error()
        if axis is None or str(axis) == self.axis:
            self.envelope.moving(None)     # braking: where it ends is not the old target
        raw = self._frame(f"HLT {self.axis if axis is None else axis}")
        self.t.check_quiet(raw)
        self.t.write(raw)
        code = self.error()
        if code not in (0, 10):
            raise CommandRejected(self.name, f"error {code}: {GCS_ERRORS.get(code, '')}", raw, str(code), code)

    def stop(self) -> None:
        """``STP``: stop all axes and the wave generator, then confirm: ``ERR?`` reads 10
        (or 0) and ``#5`` reports no moving axis within ``stop_settle`` s. Raises
        InstrumentError when the stop is not confirmed; after a lost reply #24 is sent too."""
        raw = self._frame("STP")
        try:
            self.t.flush()               # a stop goes out whatever was left on the link
            self.t.write(raw)
            code = self.error()
        except InstrumentError as exc:
            self._try_emergency()
            raise InstrumentError(self.name, f"stop not confirmed: {exc}", raw, exc.reply) from exc
        if code not in (0, 10):
            raise CommandRejected(self.name, f"stop not confirmed: error {code}: "
                                  f"{GCS_ERRORS.get(code, 'controller error')}", raw, str(code), code)
        self._clear_pending = False
        deadline = clock.now() + self.stop_settle
        while (mask := self._stop_mask(raw)) != 0:
            if clock.now() > deadline:
                raise InstrumentError(self.name, f"stop not confirmed: #5 still reports moving axes "
                                      f"(mask 0x{mask:X}) {self.stop_settle:g} s after STP", raw,
                                      f"{mask:X}")
            clock.sleep(0.01)
        self._waving = False
        self._estopped = None            # stopped and confirmed: motion may be commanded again
        self.envelope.still(self._velocity)

    def _stop_mask(self, raw: bytes) -> int:
        try:
            return self.moving_mask()
        except InstrumentError as exc:
            raise InstrumentError(self.name, f"stop not confirmed: #5 failed: {exc}", raw,
                                  exc.reply) from exc

    def _try_emergency(self) -> None:
        with contextlib.suppress(InstrumentError):
            self.emergency_stop()

    def emergency_stop(self) -> None:
        """#24 (0x18): stop all motion now. Needs no reply; the error 10 it sets is cleared
        before the next set command."""
        self._estopped = clock.now()     # set first: a move racing the write is refused too
        self.t.write(self._frame(b"\x18"))
        self._clear_pending = True

    # --- wave generator (E-7xx) -----------------------------------------------------------
    def servo_cycle_time(self) -> float:
        """The servo update time (s): ``SPA? 1 0x0E000200`` (PIPython getservotime), read once."""
        if self._servo_cycle is None:
            cmd = f"SPA? 1 0x{SERVO_UPDATE_TIME:08X}"
            line = self.query_one(cmd)
            key, sep, value = line.partition("=")
            parts = key.split()
            ok = sep and len(parts) == 2 and parts[0] == "1"
            try:
                ok = ok and int(parts[1], 16 if parts[1].lower().startswith("0x") else 10) == SERVO_UPDATE_TIME
            except ValueError:
                ok = False
            if not ok:
                raise ProtocolError(self.name, "SPA? reply is not '1 0x0E000200=value'", cmd, line)
            cycle = parse_float(value, self.name, cmd, line)
            if not 0 < cycle < 1:
                raise ProtocolError(self.name, f"servo cycle time {cycle!r} s is not plausible", cmd, line)
            self._servo_cycle = cycle
        return self._servo_cycle

    def wave_sine(self, frequency: float, amplitude_pp: float, offset: float, cycles: int = 0,
                  table: int = 1, generator: int = 1, servo_cycle: float | None = None,
                  table_length: int = 8192, settle_timeout: float = 5.0) -> dict:
        """Drive the axis with the controller's wave generator: a ``SIN_P`` curve of
        ``amplitude_pp`` (m) about ``offset`` (m) at ``frequency`` (Hz), ``cycles`` times (0:
        until stopped). The limits are checked first; the wave is defined (``WAV``), tied to
        the generator (``WSL``), counted (``WGC``) and clocked (``WTR``) from the servo cycle
        read from the controller; the axis is moved to the wave's first point and, once on
        target, the generator is started (``WGO``), as PIPython's wavegenerator sample does."""
        if not (frequency > 0 and amplitude_pp > 0 and math.isfinite(frequency)
                and math.isfinite(amplitude_pp) and math.isfinite(offset)):
            raise LimitError(self.name, f"wave {frequency!r} Hz, {amplitude_pp!r} m needs positive "
                             "finite numbers", "WAV")
        lo, hi = self._allowed(self.axis)
        start = offset - amplitude_pp / 2
        if start < lo - 1e-12 or offset + amplitude_pp / 2 > hi + 1e-12:
            raise LimitError(self.name, f"wave {start:.6g}..{offset + amplitude_pp / 2:.6g} m "
                             f"leaves the soft limits [{lo:.6g}, {hi:.6g}] m", "WAV")
        cycle = servo_cycle if servo_cycle is not None else self.servo_cycle_time()
        rate = 1
        points = round(1.0 / (frequency * cycle))
        while points > table_length:
            rate += 1
            points = round(1.0 / (frequency * cycle * rate))
        if points < 8:
            raise LimitError(self.name, f"{frequency:g} Hz needs fewer than 8 points per period at a "
                             f"{cycle * 1e6:g} us servo cycle", "WAV")
        a, o = amplitude_pp / self.scale, start / self.scale
        self._waving = True          # the wave's speed is not VEL's: unchecked while it runs
        self.send(f"WAV {table} X SIN_P {points} {a:.6f} {o:.6f} {points} 0 {points // 2}")
        self.send(f"WSL {generator} {table}")
        self.send(f"WGC {generator} {int(cycles)}")
        self.send(f"WTR {generator} {rate} 0")
        self.move_to(start)
        self.wait_on_target(timeout=settle_timeout)
        self._motion_allowed("WGO")
        self.send(f"WGO {generator} 1")
        return {"points": points, "table_rate": rate, "frequency": 1.0 / (points * cycle * rate),
                "servo_cycle": cycle, "start": start}

    def wave_stop(self, generator: int = 1) -> None:
        self.send(f"WGO {generator} 0")
        self._waving = False
        self.envelope.reset()

    def wave_running(self, generator: int = 1) -> bool:
        text = self._axis_values("WGO?", [str(generator)])[str(generator)]
        return parse_int(text, self.name, f"WGO? {generator}", text) != 0

    # --- single-byte commands ---------------------------------------------------------------
    def moving_mask(self) -> int:
        """#5: bitmask of the moving axes (hex)."""
        reply = self._exchange(b"\x05", retry=True)[0]
        return parse_int(reply, self.name, self._frame(b"\x05"), reply, base=16)

    def ready(self) -> bool:
        """#7: controller ready (0xB1) or busy (0xB0)."""
        reply = self._exchange(b"\x07", retry=True)[0]
        if reply not in ("\xb1", "\xb0"):
            raise ProtocolError(self.name, "#7 reply is neither 0xB1 nor 0xB0", self._frame(b"\x07"),
                                reply.encode("latin-1"))
        return reply == "\xb1"

    def close(self) -> None:
        self.t.close()


# --- registry -----------------------------------------------------------------------------------

def _spec():
    from typing import Annotated

    from capillab.quantities import Quantity

    from .interfaces import (
        EmergencyStoppable,
        Positioner,
        Referenceable,
        Servoed,
        Stoppable,
        TravelLimited,
    )
    from .registry import STOP_STAGE, DriverSpec, LinkConfig
    from .transport import open_driver

    class PIGCS2Config(LinkConfig):
        timeout: Annotated[float, Quantity("s", gt=0, le=60)] = 0.5      # short on the motion path (issue 11)
        model: str = "C-863"
        axis: str | None = None
        address: int | None = None
        unit_scale: float | None = None
        servo_cycle: Annotated[float, Quantity("s", gt=0)] | None = None
        stop_settle: Annotated[float, Quantity("s", gt=0, le=10)] = 0.5
        following_error: Annotated[float, Quantity("m", gt=0, le=1e-3)] | None = None  # None: FOLLOWING_ERRORS by model
        rest_window: Annotated[float, Quantity("m", gt=0, le=1e-3)] | None = None  # None: REST_WINDOWS by model
        profile_lag: Annotated[float, Quantity("s", ge=0, le=1)] | None = None  # None: PROFILE_LAGS; 0: no rule 4
        #: the stage's maximum velocity (default: the model table MAX_VELOCITY)
        max_velocity: Annotated[float, Quantity("m/s", gt=0, le=1.0)] | None = None

    def ratings(config, ratings_of):
        if config.max_velocity is not None:
            return {"velocity": (config.max_velocity, "the bench file's max_velocity")}
        return {"velocity": MAX_VELOCITY[config.model]} if config.model in MAX_VELOCITY else {}

    def build(config, name, deps, env):
        def make(transport):
            return PIGCS2(transport, name=name, model=config.model, axis=config.axis,
                          address=config.address, unit_scale=config.unit_scale,
                          servo_cycle=config.servo_cycle, stop_settle=config.stop_settle,
                          following_error=config.following_error or FOLLOWING_ERRORS.get(config.model,
                                                                                        FOLLOWING_ERROR),
                          rest_window=config.rest_window or REST_WINDOWS.get(config.model),
                          profile_lag=(config.profile_lag if config.profile_lag is not None
                                       else PROFILE_LAGS.get(config.model)))

        return open_driver(config, name, make)

    return DriverSpec("pi-gcs2", PIGCS2Config, build,
                      (Positioner, Referenceable, Servoed, Stoppable, EmergencyStoppable, TravelLimited),
                      simulator="pi-c863", stop_rank=STOP_STAGE, ratings=ratings,
                      description="PI GCS 2.0 controller (C-863 Mercury, E-709/E-712/E-727)")


SPEC = _spec()
