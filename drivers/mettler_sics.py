"""Mettler Toledo balance on its MT-SICS interface (RS-232 or USB virtual COM port).

MT-SICS ("Mettler Toledo Standard Interface Command Set") is plain ASCII: upper-case commands,
each closed by CR LF; every command is answered by one line (``SIR`` by a line per reading
until it is cancelled), the answer starting with the command's own name as its ID.

Sources (read for the bytes; no code copied):

- [RM] Mettler Toledo, "MT-SICS Interface Command, Reference Manual for Weigh Modules"
  (public copy: manualmachine.com/mettlertoledo/mtsics/20840109-reference-manual):
  sec. 2.1 "Command formats", p. 6 (commands in upper case, parameters separated by a blank,
  every command closed by CR LF); sec. 2.1.2.1 "Format of responses with weight value", p. 8
  (``ID Status WeightValue Unit``: ID the command's name, status ``S`` stable / ``D``
  dynamic, the weight right-aligned in a 10-character field, the unit as actually set);
  sec. 2.1.3.1 "Command-specific error messages", p. 10 (``I`` not executable at present,
  ``+`` / ``-`` over- / underload, ``L`` parameter not executable); sec. 2.1.3.2 "General
  error messages", p. 10 (``ES`` syntax error: the command is not recognised; ``ET``
  transmission error: a faulty command, e.g. a parity error; ``EL`` logical error: the
  command cannot be executed); "@ - Cancel", p. 15.
- [AT] Mettler Toledo AT balances, Operating instructions, "Basic information on data
  interchange with the balance", p. 87 (manualshelf.com): ``S`` -> ``S S WeightValue Unit``,
  ``S I``, ``S +``, ``S -``; the example ``S S     100.00 g``.
- [JS] Mettler Toledo JS series, Operating instructions, p. 30: ``SI`` the net weight
  irrespective of stability; ``SIR`` the same, repeatedly; ``Z`` zero; ``@`` reset to the
  power-on state without zeroing.
- [OH] OHAUS 7000 Series Indicators, Instruction manual, p. EN-105 (its MT-SICS
  implementation): ``SIR`` sends ``S S``/``S D`` lines until it is overwritten and cancelled
  by ``S``, ``SI``, ``SR`` or ``@``; ``Z`` -> ``Z A`` done, ``Z I`` not executable, ``Z +`` /
  ``Z -`` zero-setting range exceeded, the balance waiting up to 3 s for stability; ``@`` ->
  ``I4 A "<serial number>"``.

Masses are returned in kg (SI) together with the value and the unit exactly as sent
(``MassReading``); a unit the driver does not know is a ProtocolError, never a guess.

ASSUMPTIONS (what the public pages leave open; overridable where it says so)

| what | value | source / how to override |
|---|---|---|
| line settings | 9600 8N1 (bench URL ``?baudrate=``) | factory setting quoted by public drivers (Atlantis-Software/mt-sics README); the URL carries the port's own |
| ``I4`` reply | ``I4 A "<serial>"``, ``I4 I`` not executable | [OH] p. EN-105 (``@``'s reply is the I4 reply); [RM] sec. 2.1.2.2 p. 9 (responses without weight value: ``ID Status "text"``) |
| ``T`` reply | ``T S WeightValue Unit`` (the tare taken), ``T I``, ``T +`` / ``T -`` (taring range) | by analogy with ``S`` and ``Z`` ([RM] sec. 2.1.3.1 p. 10); not seen verbatim |
| waiting for stability | ``S``, ``Z`` and ``T`` may answer only when the balance is stable | [OH] (3 s for ``Z``); the driver waits up to ``stable_timeout`` (default 10 s, config) |
| stopping ``SIR`` | ``SI`` (cancels it, [OH]) then ``I4`` as a marker; weight lines before the ``I4`` reply are discarded | ``@`` would also cancel it but resets the balance (its tare, on some models: [OH]) |
| stale lines | a reply whose ID is not the command's name is a ProtocolError | [RM] p. 8 (the ID repeats the command) |
| units | g, mg, ug, kg, ct, lb, oz, ozt, dwt, GN (the usual MT-SICS unit names) | any other unit is a ProtocolError naming it |
"""  # noqa: E501
from __future__ import annotations

import contextlib
import math
import re

from .errors import NUMBER, CommandRejected, InstrumentError, OutOfRange, ProtocolError
from .interfaces import MassReading
from .transport import Transport

#: unit as sent -> kg (the international avoirdupois pound, carat 200 mg, troy ounce, grain)
UNITS = {
    "kg": 1.0, "g": 1e-3, "mg": 1e-6, "ug": 1e-9, "\xb5g": 1e-9, "ct": 2e-4,
    "lb": 0.45359237, "oz": 0.45359237 / 16, "ozt": 0.0311034768, "dwt": 0.0311034768 / 20,
    "GN": 6.479891e-5,
}
#: general errors, [RM] sec. 2.1.3.2 p. 10
GENERAL_ERRORS = {
    "ES": "syntax error: the balance did not recognise the command",
    "ET": "transmission error: the balance received a faulty command (parity, interface break)",
    "EL": "logical error: the balance cannot execute the command",
}
#: command-specific statuses, [RM] sec. 2.1.3.1 p. 10 ([AT] p. 87 for S, [OH] for Z)
STATUS = {
    "I": "not executable at present (busy, or no stable weight within the balance's timeout)",
    "L": "parameter not executable",
    "+": "overload (above the weighing, zeroing or taring range)",
    "-": "underload (below the weighing, zeroing or taring range)",
}
_WEIGHT = re.compile(r"^(?P<id>\S+) (?P<status>[SD]) +(?P<value>\S+) +(?P<unit>\S+)$")
_TEXT = re.compile(r'^(?P<id>\S+) A "(?P<text>[^"]*)"$')


def parse_weight(line: str, command: str, name: str = "balance") -> MassReading:
    """One weight reply (``S S 100.00 g``, ``S D ...``) -> MassReading; every other reply is
    the typed error it stands for ([RM] p. 8 and p. 10)."""
    text = line.strip("\r\n")
    reply_id = command[:1] if command in ("S", "SI", "SIR") else command
    _check_error(text, command, name, reply_id)
    m = _WEIGHT.match(text.strip())
    if not m or m.group("id") != reply_id:
        raise ProtocolError(name, "not a weight reply", command, line)
    value, unit = m.group("value"), m.group("unit")
    if not NUMBER.fullmatch(value):
        raise ProtocolError(name, "weight is not a number", command, line)
    if unit not in UNITS:
        raise ProtocolError(name, f"unknown weight unit {unit!r}", command, line)
    number = float(value)
    if not math.isfinite(number):
        raise ProtocolError(name, "non-finite weight", command, line)
    return MassReading(number * UNITS[unit], m.group("status") == "S", number, unit)


def _check_error(text: str, command: str, name: str, reply_id: str) -> None:
    word = text.strip()
    if word in GENERAL_ERRORS:
        raise CommandRejected(name, GENERAL_ERRORS[word], command, text, code=word)
    parts = word.split()
    if len(parts) == 2 and parts[0] == reply_id and parts[1] in STATUS:
        status = parts[1]
        if status in "+-":
            raise OutOfRange(name, STATUS[status], command, text)
        raise CommandRejected(name, STATUS[status], command, text, code=status)


class MettlerSICS:
    """An MT-SICS balance on a Transport: ``Balance`` (mass in kg with its stability) and
    ``Tareable``."""

    def __init__(self, transport: Transport, name: str = "balance", model: str = "Mettler Toledo MT-SICS",
                 stable_timeout: float = 10.0, connect: bool = True):
        self.t, self.name, self.model = transport, name, model
        self.stable_timeout = float(stable_timeout)
        self.serial = ""
        if connect:
            self.serial = self.synchronise()

    # --- wire -------------------------------------------------------------------------------
    def _send(self, command: str) -> None:
        self.t.write(command.encode("ascii") + b"\r\n")

    def _read(self, command: str, overall: float | None = None) -> str:
        # a balance stays silent while it waits for stability: no idle limit shorter than that
        raw = (self.t.read_until(b"\r\n", idle=overall, overall=overall) if overall
               else self.t.read_until(b"\r\n"))
        try:
            return raw.decode("ascii")
        except UnicodeDecodeError:
            raise ProtocolError(self.name, "reply is not ASCII", command, raw) from None

    def _query(self, command: str, overall: float | None = None) -> str:
        self._send(command)
        return self._read(command, overall)

    def _text(self, command: str, line: str) -> str:
        reply_id = "I4" if command == "@" else command
        _check_error(line, command, self.name, reply_id)
        m = _TEXT.match(line.strip())
        if not m or m.group("id") != reply_id:
            raise ProtocolError(self.name, f"not an {reply_id} reply", command, line)
        return m.group("text")

    def synchronise(self, max_lines: int = 200) -> str:
        """Cancel any repeated output (``SI``, [OH]) and read up to the ``I4`` reply, dropping
        the weight lines before it; returns the serial number. Used at connect and to stop
        ``SIR``."""
        self._send("SI")
        self._send("I4")
        for _ in range(max_lines):
            line = self._read("I4")
            if line.startswith("I4"):
                return self._text("I4", line)
            if not (line.startswith("S ") or line.strip() in GENERAL_ERRORS):
                raise ProtocolError(self.name, "unexpected line while synchronising", "I4", line)
        raise ProtocolError(self.name, f"no I4 reply within {max_lines} lines", "I4")

    # --- commands -----------------------------------------------------------------------------
    def reset(self) -> str:
        """``@``: back to the power-on state without zeroing; answers the serial number
        ([RM] "@ - Cancel" p. 15; [OH] p. EN-105)."""
        self.serial = self._text("@", self._query("@"))
        return self.serial

    def serial_number(self) -> str:
        """``I4``: the serial number ([OH]; [RM] sec. 2.1.2.2 p. 9)."""
        return self._text("I4", self._query("I4"))

    def read_mass(self, stable: bool = False) -> MassReading:
        """``SI`` (now, stable or not) or, with ``stable``, ``S`` (the next stable weight,
        waiting up to ``stable_timeout``) ([AT] p. 87; [JS] p. 30)."""
        command = "S" if stable else "SI"
        line = self._query(command, self.stable_timeout if stable else None)
        return parse_weight(line, command, self.name)

    def stream(self, count: int) -> list[MassReading]:
        """``count`` readings of ``SIR`` (the balance's own rate), then stopped ([OH])."""
        if count < 1:
            raise ValueError(f"{self.name}: count must be >= 1, got {count}")
        self._send("SIR")
        out: list[MassReading] = []
        try:
            for _ in range(count):
                out.append(parse_weight(self._read("SIR"), "SIR", self.name))
        finally:
            with contextlib.suppress(InstrumentError):
                self.synchronise()
        return out

    def zero(self) -> None:
        """``Z``: zero the balance on the next stable weight (``Z A``); ``Z I`` is a
        CommandRejected, ``Z +`` / ``Z -`` an OutOfRange ([OH] p. EN-105)."""
        line = self._query("Z", self.stable_timeout)
        _check_error(line, "Z", self.name, "Z")
        if line.strip() != "Z A":
            raise ProtocolError(self.name, "not a Z reply", "Z", line)

    def tare(self) -> float:
        """``T``: tare on the next stable weight; returns the tare taken, in kg
        (``T S WeightValue Unit``; ASSUMPTIONS)."""
        line = self._query("T", self.stable_timeout)
        _check_error(line, "T", self.name, "T")
        m = _WEIGHT.match(line.strip())
        if not m or m.group("id") != "T" or m.group("status") != "S":
            raise ProtocolError(self.name, "not a T reply", "T", line)
        return parse_weight(f"S S {m.group('value')} {m.group('unit')}", "S", self.name).mass

    def identity(self) -> dict:
        return {"instrument": self.name, "model": self.model, "serial": self.serial,
                "units": {"mass": "kg"}}

    def close(self) -> None:
        self.t.close()


# --- registry -----------------------------------------------------------------------------------

def _spec():
    from typing import Annotated

    from capillab.quantities import Quantity

    from .interfaces import Balance, Tareable
    from .registry import DriverSpec, LinkConfig
    from .transport import open_driver

    class SICSConfig(LinkConfig):
        timeout: Annotated[float, Quantity("s", gt=0, le=60)] = 1.0
        stable_timeout: Annotated[float, Quantity("s", gt=0, le=600)] = 10.0
        model: str = "Mettler Toledo MT-SICS"

    def build(config, name, deps, env):
        def make(transport):
            return MettlerSICS(transport, name=name, model=config.model,
                               stable_timeout=config.stable_timeout)

        return open_driver(config, name, make)

    return DriverSpec("mettler-sics", SICSConfig, build, (Balance, Tareable), simulator="mettler-balance",
                      description="Mettler Toledo balance, MT-SICS over RS-232/USB serial")


SPEC = _spec()
