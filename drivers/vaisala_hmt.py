"""Vaisala HMT330-series humidity and temperature transmitter on its RS-232 user port.

ASCII commands ending with CR, case-insensitive (Vaisala HMT310 User's Guide M210619EN-E,
p. 40, "List of Serial Commands", Table 6: ``R`` start continuous outputting, ``S`` stop it,
``SEND`` output a reading once, ``INTV``, ``SMODE``; the HMT330 guide M210566EN-K lists the
same set). ``FORM`` sets the output format of ``SEND`` and ``R`` from quantities and modifiers
and answers ``OK`` (HMT330 User's Guide M210566EN-K, p. 102, Table 27 "FORM Command
Modifiers" and its examples: ``form "RH=" 4.2 rh U5 #t "T=" t U3 #r #n`` -> ``OK``, then
``send`` -> ``RH= 16.03%RH T= 74.66'F``). At connect the driver stops any continuous output
(``S``) and sets its own format, so a reading is one line it can parse whatever the
transmitter was left with. Humidity is returned as a fraction (0..1), temperature in K.

ASSUMPTIONS (what the public pages leave open)

| what | value | source / how to override |
|---|---|---|
| echo | off: a command's own characters are not sent back | HMT130 User's Guide p. 51 (ECHO, default OFF); a leading ``>`` prompt is skipped |
| reply terminator | CR LF, set by the format's ``#r #n`` | M210566EN-K p. 102 (``#r``, ``#n`` modifiers) |
| reply to ``S`` in STOP mode | nothing | the guides show none; the input is flushed after it |
| unknown command | a line other than ``OK`` (``Unknown command``) | not documented here: anything but ``OK`` after FORM is a CommandRejected |
| a failed probe | ``***`` in place of the number | not documented here: any non-number is a ProtocolError |
| units | metric (``%RH``, ``'C``); ``'F`` is converted | UNIT command, M210619EN-E p. 40 Table 7 |
"""  # noqa: E501
from __future__ import annotations

import math
import re

from .errors import NUMBER, CommandRejected, InstrumentError, ProtocolError
from .transport import Transport

#: the driver's own output format (M210566EN-K p. 102, Table 27 modifiers)
FORM = '"RH=" 4.2 RH U5 #t "T=" 4.2 T U3 #r #n'
_READING = re.compile(r"^RH=\s*(?P<rh>\S+?)\s*%RH\s+T=\s*(?P<t>\S+?)\s*'(?P<unit>[CF])$")


def parse_reading(line: str, name: str = "hmt330", command: str | None = None) -> tuple[float, float]:
    """(RH fraction, T in K) from one output line of the driver's FORM; ProtocolError for a line
    that does not match, a non-number (``***``), a non-finite value or RH outside 0-100 %."""
    m = _READING.match(line.strip())
    if not m:
        raise ProtocolError(name, "reading does not match the output format", command, line)
    for key in ("rh", "t"):
        if not NUMBER.fullmatch(m.group(key)):
            raise ProtocolError(name, f"{'humidity' if key == 'rh' else 'temperature'} is not a number",
                                command, line)
    rh, t = float(m.group("rh")), float(m.group("t"))
    if not (math.isfinite(rh) and math.isfinite(t)):
        raise ProtocolError(name, "non-finite reading", command, line)
    if not -1.0 <= rh <= 101.0:
        raise ProtocolError(name, f"relative humidity {rh} % outside 0-100 %", command, line)
    celsius = (t - 32.0) * 5.0 / 9.0 if m.group("unit") == "F" else t
    return min(max(rh, 0.0), 100.0) / 100.0, celsius + 273.15


class VaisalaHMT:
    """HMT330 (or HMT310/HMP family with the same commands) on a Transport."""

    def __init__(self, transport: Transport, name: str = "hmt330", configure: bool = True,
                 model: str = "Vaisala HMT330"):
        self.t, self.name, self.model = transport, name, model
        self.form = FORM
        if configure:
            self.configure()

    # --- wire ---------------------------------------------------------------------------
    def _line(self, command: str) -> str:
        frame = command.encode("ascii") + b"\r"
        self.t.check_quiet(frame)      # a duplicated or late line waiting is a fault, not the answer
        self.t.write(frame)
        raw = self.t.read_until(b"\n")
        try:
            text = raw.decode("ascii")
        except UnicodeDecodeError:
            raise ProtocolError(self.name, "reply is not ASCII", command, raw) from None
        return text.strip().lstrip(">").strip()

    def configure(self) -> None:
        """Stop any continuous output (``S``), drop what was pending, set the driver's FORM."""
        self.t.write(b"S\r")
        self.t.flush()
        command = f"FORM {self.form}"
        reply = self._line(command)
        if reply.upper() != "OK":
            raise CommandRejected(self.name, "FORM not accepted", command, reply)

    # --- readings -------------------------------------------------------------------------
    def read_humidity(self) -> tuple[float, float]:
        """One reading (``SEND``): (relative humidity 0..1, temperature K)."""
        return parse_reading(self._line("SEND"), self.name, "SEND")

    def stream(self, count: int) -> list[tuple[float, float]]:
        """``count`` readings of the continuous output (``R``), then ``S``: each line as the
        transmitter sends it at its output interval (INTV)."""
        if count < 1:
            raise ValueError(f"{self.name}: count must be >= 1, got {count}")
        self.t.write(b"R\r")
        out = []
        try:
            for _ in range(count):
                raw = self.t.read_until(b"\n")
                out.append(parse_reading(raw.decode("ascii", "replace").strip().lstrip(">"), self.name, "R"))
        finally:
            try:
                self.t.write(b"S\r")
                self.t.flush()
            except InstrumentError:
                pass
        return out

    def identity(self) -> dict:
        return {"instrument": self.name, "model": self.model, "form": self.form,
                "units": {"humidity": "fraction of saturation", "temperature": "K"}}

    def close(self) -> None:
        self.t.close()


# --- registry -----------------------------------------------------------------------------------

def _spec():
    from typing import Annotated

    from capillab.quantities import Quantity

    from .interfaces import HumiditySensor
    from .registry import DriverSpec, LinkConfig
    from .transport import open_driver

    class HMTConfig(LinkConfig):
        timeout: Annotated[float, Quantity("s", gt=0, le=60)] = 2.0
        model: str = "Vaisala HMT330"

    def build(config, name, deps, env):
        def make(transport):
            return VaisalaHMT(transport, name=name, model=config.model)

        return open_driver(config, name, make)

    return DriverSpec("vaisala-hmt330", HMTConfig, build, (HumiditySensor,), simulator="vaisala-hmt330",
                      description="Vaisala HMT330 humidity/temperature transmitter (RS-232 ASCII)")


SPEC = _spec()
