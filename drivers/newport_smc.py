"""Newport SMC100CC / SMC100PP single-axis motion controller (ASCII over RS-232).

Source: Newport, "SMC100CC & SMC100PP Single-Axis DC or Stepper Motion Controller/Driver,
User's Manual", EDH0206En2042 (04/16):

- sec. 6.3 Command syntax: ``nnAAxx`` = controller address (1-31), a two-letter command, an
  optional value or ``?``; blanks are ignored; a dot is the decimal separator; a command is
  executed when its terminator CR LF arrives; one command per line.
- sec. 6.5 command set, as used here: ``VE`` (version string), ``ID?`` (stage identifier),
  ``TS`` (``1TSabcdef``: positioner error as 4 hex digits, controller state as 2), ``TE``
  (``1TE@``: the last command error, a letter, ``@`` = none; reading clears it), ``OR``
  (home search), ``PA`` (move absolute), ``TP`` (``1TPvalue``: current position), ``VA``
  (velocity), ``ST`` (stop motion), ``SL?`` / ``SR?`` (negative / positive software limits).
  Set commands send no reply; a query's reply repeats the address and the command.

Public drivers read for the reply formats (not copied): QuTech QMI
``qmi/instruments/newport/single_axis_motion_controller.py`` (TE / TS parsing, CR LF
terminators) and magao-x ``smc100ccCtrl`` tests (``1TE@\\r\\n``).

ASSUMPTIONS (not settled by the public material; override by config where it says so):

| item | value | why |
|------|-------|-----|
| position unit | mm (``unit_scale`` = 1e-3 m) | the SMC100 reports in the stage's own unit; linear Newport stages use mm |
| baud rate | 57600 8N1, XON/XOFF (bench URL) | the manual's factory setting (sec. 2) as read in public drivers |
| ready states | 32-38 READY (also READY T) | the TS state table (0A-11 NOT REFERENCED, 14 CONFIGURATION, 1E/1F HOMING, 28 MOVING, 3C-3F DISABLE, 46/47 JOGGING/TRACKING) |
| error letter after a refused PA | any letter | PA beyond the software limits: C or G depending on the firmware; the driver checks limits before sending |
| home timeout | 60 s | stage dependent |
| stop settle | 0.5 s | ST decelerates at the configured acceleration (sec. 6.5 ST); a stop whose TS still reads MOVING after this is not confirmed |
| following error | 5 um (``following_error``) | the allowance of the position plausibility check (drivers/plausibility.py: speed, direction towards the PA target, and at rest after READY); the SMC100's own following-error limit (FE) trips far beyond |
| PA while MOVING | accepted, the new target replaces the old | how segmented moves (protocols/motion.py BoundedMove) extend a segment; a controller that refuses it latches error M, which the driver reports |

Every query first checks that nothing unasked waits on the link (a duplicated or late reply
is a StaleReply, Transport.check_quiet). A position reading is checked against the commanded
motion since the last good one (drivers/plausibility.py MotionEnvelope): ``VA`` sets the
velocity bound, ``PA`` the target, READY the axis at rest on it.
"""  # noqa: E501
from __future__ import annotations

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

ASSUMPTIONS = {
    "unit_scale": 1e-3,
    "baudrate": 57600,
    "home_timeout": 60.0,
    "stop_settle": 0.5,
}

#: TE error letters (manual sec. 6.5, TE / TB)
COMMAND_ERRORS = {
    "A": "unknown message code or floating point controller address",
    "B": "controller address not correct",
    "C": "parameter missing or out of range",
    "D": "command not allowed",
    "E": "home sequence already started",
    "F": "ESP stage name unknown",
    "G": "displacement out of limits",
    "H": "command not allowed in NOT REFERENCED state",
    "I": "command not allowed in CONFIGURATION state",
    "J": "command not allowed in DISABLE state",
    "K": "command not allowed in READY state",
    "L": "command not allowed in HOMING state",
    "M": "command not allowed in MOVING state",
    "N": "current position out of software limit",
    "S": "communication time out",
    "U": "error during EEPROM access",
    "V": "error during command execution",
    "W": "command not allowed for PP version",
    "X": "command not allowed for CC version",
}
#: TS positioner error bits (manual sec. 6.5, TS)
POSITIONER_ERRORS = {
    0x0200: "80 W output power exceeded", 0x0100: "DC voltage too low", 0x0080: "wrong ESP stage",
    0x0040: "homing time out", 0x0020: "following error", 0x0010: "short circuit detection",
    0x0008: "RMS current limit", 0x0004: "peak current limit", 0x0002: "positive end of run",
    0x0001: "negative end of run",
}
NOT_REFERENCED = {"0A", "0B", "0C", "0D", "0E", "0F", "10", "11"}
READY = {"32", "33", "34", "35", "36", "37", "38"}
HOMING = {"1E", "1F"}
MOVING = {"28"}


class SMC100:
    """One SMC100 axis; positions in m and speeds in m/s at the boundary."""

    def __init__(self, transport, address: int = 1, name: str = "smc100",
                 unit_scale: float = ASSUMPTIONS["unit_scale"], home_timeout: float = ASSUMPTIONS["home_timeout"],
                 read_limits: bool = True, stop_settle: float = ASSUMPTIONS["stop_settle"],
                 following_error: float = FOLLOWING_ERROR):
        if not 1 <= int(address) <= 31:
            raise ValueError(f"{name}: SMC100 address must be 1..31, got {address}")
        self.t = transport
        self.address = int(address)
        self.name = name
        self.scale = float(unit_scale)
        self.home_timeout = float(home_timeout)
        self.stop_settle = float(stop_settle)
        self.envelope = MotionEnvelope(name, following_error)
        self._velocity: float | None = None
        self._limits = (-math.inf, math.inf)
        if read_limits:
            self._limits = (self._query_float("SL?"), self._query_float("SR?"))

    # --- wire ---------------------------------------------------------------------------
    def _frame(self, command: str) -> bytes:
        return f"{self.address}{command}\r\n".encode("ascii")

    def send(self, command: str) -> None:
        """A set command (no reply), then TE: a latched error is CommandRejected."""
        self.t.write(self._frame(command))
        self.check_error(command)

    def _ask(self, command: str) -> str:
        frame = self._frame(command)
        self.t.check_quiet(frame)
        self.t.write(frame)
        raw = self.t.read_until(b"\r\n")
        text = raw.decode("latin-1").rstrip("\r\n")
        head = f"{self.address}{command.rstrip('?')}"
        if not text.startswith(head):
            raise ProtocolError(self.name, f"reply does not start with {head!r}", frame, raw)
        return text[len(head):].strip()

    def check_error(self, after: str = "TE") -> None:
        code = self._ask("TE")
        if len(code) != 1:
            raise ProtocolError(self.name, "TE reply is not one letter", self._frame("TE"), code.encode())
        if code != "@":
            raise CommandRejected(self.name, f"error {code}: {COMMAND_ERRORS.get(code, 'unknown error code')}",
                                  self._frame(after), f"{self.address}TE{code}", code=code)

    def _query_float(self, command: str) -> float:
        text = self._ask(command)
        if not NUMBER.fullmatch(text):
            raise ProtocolError(self.name, "not a number", self._frame(command), text.encode("latin-1"))
        value = float(text)
        if not math.isfinite(value):
            raise ProtocolError(self.name, "not a finite number", self._frame(command), text.encode("latin-1"))
        return value * self.scale

    # --- state --------------------------------------------------------------------------
    def status(self) -> tuple[int, str]:
        """TS: (positioner error bits, controller state as two hex digits)."""
        text = self._ask("TS")
        if not re.fullmatch(r"[0-9A-Fa-f]{6}", text):
            raise ProtocolError(self.name, "TS reply is not 4 + 2 hex digits", self._frame("TS"), text.encode())
        return int(text[:4], 16), text[4:].upper()

    def _checked_state(self) -> str:
        bits, state = self.status()
        active = [msg for bit, msg in POSITIONER_ERRORS.items() if bits & bit]
        if active:
            raise InstrumentError(self.name, "positioner error: " + ", ".join(active), self._frame("TS"),
                                  f"{self.address}TS{bits:04X}{state}")
        return state

    def identity(self) -> dict:
        return {"instrument": self.name, "kind": "Newport SMC100", "version": self._ask("VE"),
                "stage": self._ask("ID?"), "address": self.address, "limits": list(self._limits)}

    # --- Referenceable ------------------------------------------------------------------
    def referenced(self) -> bool:
        return self._checked_state() not in NOT_REFERENCED

    def reference(self) -> None:
        """OR (home search), then wait for READY from HOMING. The home search's speed is the
        controller's own: the next position is a new baseline for the plausibility check."""
        self.envelope.reset()
        self.send("OR")
        end = clock.now() + self.home_timeout
        while True:
            state = self._checked_state()
            if state in READY:
                return
            if state not in HOMING:
                raise InstrumentError(self.name, f"home search ended in state {state}", self._frame("OR"))
            if clock.now() > end:
                self.stop()
                raise InstrumentTimeout(self.name, f"home search not done within {self.home_timeout:g} s",
                                        self._frame("OR"))
            clock.sleep(0.01)

    # --- Positioner ---------------------------------------------------------------------
    def limits(self) -> tuple[float, float]:
        return self._limits

    def move_to(self, position: float) -> None:
        position = float(position)
        lo, hi = self._limits
        if not math.isfinite(position) or not lo - 1e-12 <= position <= hi + 1e-12:
            raise LimitError(self.name, f"target {position:.7g} m outside the software limits "
                             f"[{lo:.7g}, {hi:.7g}] m", f"PA{position / self.scale:.6f}")
        self.envelope.moving(position)
        self.send(f"PA{position / self.scale:.6f}")

    def position(self) -> float:
        """TP in m, checked against the commanded motion since the last good reading
        (drivers/plausibility.py): one that cannot be true is a ProtocolError naming the
        command and the reply, and is not remembered."""
        t_query = clock.now()
        value = self._query_float("TP")
        return self.envelope.check(value, t_query, clock.now(), self._frame("TP"),
                                   f"{self.address}TP{value / self.scale:g}")

    def on_target(self) -> bool:
        state = self._checked_state()
        if state in NOT_REFERENCED:
            raise InstrumentError(self.name, f"axis not referenced (state {state})", self._frame("TS"))
        if state in READY:
            self.envelope.still(self._velocity, on_target=True)
        return state in READY

    def set_velocity(self, velocity: float) -> None:
        if not (math.isfinite(velocity) and velocity > 0):
            raise LimitError(self.name, f"velocity must be positive, got {velocity}", "VA")
        self.send(f"VA{velocity / self.scale:.6f}")
        self._velocity = float(velocity)
        self.envelope.commanded_velocity(self._velocity)

    def halt(self) -> None:
        """ST: decelerate to a stop; where it ends is not the old target."""
        self.envelope.moving(None)
        self.send("ST")

    # --- Stoppable ----------------------------------------------------------------------
    def stop(self) -> None:
        """ST (works in any state; manual sec. 6.5 ST), sent whatever was left on the link,
        then confirmed: TS no longer reads MOVING or HOMING within ``stop_settle`` s. An
        unconfirmed stop is an InstrumentError."""
        raw = self._frame("ST")
        self.envelope.moving(None)
        try:
            self.t.flush()              # a stale reply must not answer the confirmation
            self.t.write(raw)
            deadline = clock.now() + self.stop_settle
            while (state := self.status()[1]) in MOVING | HOMING:
                if clock.now() > deadline:
                    raise InstrumentError(self.name, f"stop not confirmed: TS still reads state {state} "
                                          f"{self.stop_settle:g} s after ST", raw, state)
                clock.sleep(0.01)
        except InstrumentError as exc:
            if "stop not confirmed" in str(exc):
                raise
            raise InstrumentError(self.name, f"stop not confirmed: {exc}", raw, exc.reply) from exc
        except Exception as exc:             # noqa: BLE001 - the transport's own error
            raise InstrumentError(self.name, f"stop not confirmed: {exc}", raw) from exc
        self.envelope.still(self._velocity)

    def close(self) -> None:
        self.t.close()


# --- registry -----------------------------------------------------------------------------------

def _spec():
    from typing import Annotated

    from capillab.quantities import Quantity

    from .interfaces import Positioner, Referenceable, Stoppable
    from .registry import STOP_STAGE, DriverSpec, LinkConfig
    from .transport import open_driver

    class SMC100Config(LinkConfig):
        address: int = 1
        unit_scale: float = ASSUMPTIONS["unit_scale"]
        home_timeout: Annotated[float, Quantity("s", gt=0, le=600)] = ASSUMPTIONS["home_timeout"]
        stop_settle: Annotated[float, Quantity("s", gt=0, le=10)] = ASSUMPTIONS["stop_settle"]
        following_error: Annotated[float, Quantity("m", gt=0, le=1e-3)] = FOLLOWING_ERROR
        #: the stage's maximum velocity (its data sheet); bounds speed settings before it opens
        max_velocity: Annotated[float, Quantity("m/s", gt=0, le=1.0)] | None = None

    def ratings(config, ratings_of):
        if config.max_velocity is None:
            return {}
        return {"velocity": (config.max_velocity, "the bench file's max_velocity")}

    def build(config, name, deps, env):
        def make(transport):
            return SMC100(transport, address=config.address, name=name, unit_scale=config.unit_scale,
                          home_timeout=config.home_timeout, stop_settle=config.stop_settle,
                          following_error=config.following_error)

        return open_driver(config, name, make)

    return DriverSpec("newport-smc100", SMC100Config, build, (Positioner, Referenceable, Stoppable),
                      simulator="newport-smc100", stop_rank=STOP_STAGE, ratings=ratings,
                      description="Newport SMC100CC/PP single-axis controller (RS-232, ASCII)")


SPEC = _spec()
