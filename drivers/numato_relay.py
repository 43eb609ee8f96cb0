"""A Numato Lab USB relay module switching a normally-closed solenoid valve (a gas supply's
fail-safe shut-off) over its ASCII command set.

The module is a USB CDC serial port ("USB Relay Module" user guides, numato.com/docs, section
"Command Set"; the 1, 2, 4, 8, 16 and 32 channel modules share it). A command is a line of
ASCII ending in CR; the module echoes what it receives, so every reply starts with the command
itself, then its answer line if it has one, then the prompt ``>``. Numato's own demo code
reads the answer between the echo and a three-byte tail (``adc read 0`` answered
``adc read 0\\r\\n<value>\\r\\n>``: Numato Lab sample code, "adcread.py"); the mocked module
of clssn/numato-gpio (tests/serialmock.py) answers ``id get\\r`` with
``id get\\r\\n00004711\\r\\n>``. Commands used here:

- ``relay on N`` / ``relay off N``: energise or release relay N (no answer line);
- ``relay read N``: ``on`` or ``off``;
- ``ver``: the firmware version (8 characters, ``00000008``); ``id get``: the module's ID
  (8 characters, ``00000000`` from the factory).

Relays 0-9 are numbered by their digit and relays 10-31 of the 16 and 32 channel modules by
the letters ``A``..``V`` (user guide of the 32 channel module, "relay on A" for relay 10).

The safe state: the valve is normally closed, so the relay released (``relay off``) is the
valve de-energised and closed, a state that needs neither power nor a working link to hold:
a module that loses its USB power or is reset releases every relay. ``stop()`` flushes the
link, releases the relay and confirms it by ``relay read N`` -> ``off``; a normally-open
valve would be open without power, so this driver is only for a normally-closed one.

ASSUMPTIONS

| what | value | source / how to override |
|---|---|---|
| baud rate | any (a CDC port ignores it); 19200 in the url | Numato samples open 19200 |
| an unknown command's reply | its echo and the prompt only | not published; a missing answer is a ProtocolError |
| settle time of the valve after the relay | not waited for (a few ms for a solenoid) | none |
"""
from __future__ import annotations

from .errors import CommandRejected, ProtocolError
from .transport import Transport

PROMPT = b">"
#: relay numbers as the module spells them: 0-9, then A-V for 10-31
RELAY_NAMES = "0123456789ABCDEFGHIJKLMNOPQRSTUV"


class NumatoRelay:
    """One relay of a Numato Lab USB relay module, driving a normally-closed valve."""

    def __init__(self, transport: Transport, channel: int = 0, name: str = "valve"):
        if not 0 <= channel < len(RELAY_NAMES):
            raise ValueError(f"{name}: channel must lie in 0..{len(RELAY_NAMES) - 1}, got {channel}")
        self.t, self.channel, self.name = transport, channel, name
        self.relay = RELAY_NAMES[channel]
        self.firmware = self._answer("ver")
        self.module_id = self._answer("id get")

    # --- wire ---------------------------------------------------------------------------
    def _exchange(self, command: str, answers: int) -> list[str]:
        """Send ``command``; its ``answers`` answer lines, between its echo and the prompt. The
        echo must be the command itself (the module's own record that it received exactly
        this); a command the module does not know is answered by the echo and prompt only."""
        wire = command.encode("ascii") + b"\r"
        self.t.check_quiet(wire)              # no stale reply answers this command
        self.t.write(wire)
        raw = self.t.read_until(PROMPT)
        try:
            text = raw[:-len(PROMPT)].decode("ascii")
        except UnicodeDecodeError:
            raise ProtocolError(self.name, "reply is not ASCII", command, raw) from None
        lines = [x.strip() for x in text.replace("\r", "\n").split("\n") if x.strip()]
        if not lines or lines[0] != command:
            raise ProtocolError(self.name, "reply does not start with the command's echo", command, raw)
        if len(lines) != 1 + answers:
            raise ProtocolError(self.name, f"expected {answers} answer line(s), got {len(lines) - 1}",
                                command, raw)
        return lines[1:]

    def _answer(self, command: str) -> str:
        return self._exchange(command, 1)[0]

    def _switch(self, on: bool) -> None:
        self._exchange(f"relay {'on' if on else 'off'} {self.relay}", 0)

    # --- the relay and the valve --------------------------------------------------------
    def relay_on(self) -> bool:
        """The relay's state as the module reads it: True when energised."""
        command = f"relay read {self.relay}"
        state = self._answer(command)
        if state not in ("on", "off"):
            raise ProtocolError(self.name, "relay state is neither on nor off", command, state)
        return state == "on"

    def is_open(self) -> bool:
        """A normally-closed valve is open exactly while its relay is energised."""
        return self.relay_on()

    def open_valve(self) -> None:
        """Energise the relay (the valve opens); CommandRejected unless it reads back on."""
        self._switch(True)
        if not self.relay_on():
            raise CommandRejected(self.name, "valve not opened: the relay reads off", f"relay on {self.relay}")

    def close_valve(self) -> None:
        """Release the relay (the valve closes); CommandRejected unless it reads back off."""
        self._switch(False)
        if self.relay_on():
            raise CommandRejected(self.name, "valve not closed: the relay reads on", f"relay off {self.relay}")

    def check_quiet(self) -> None:
        """StaleReply when bytes wait unasked: the module speaks only when spoken to."""
        self.t.check_quiet()

    def stop(self) -> None:
        """The safe state, whatever was left on the link: the relay released and read back
        ``off`` (the valve closed, confirmed); InstrumentError otherwise."""
        self.t.flush()
        self.close_valve()

    def identity(self) -> dict:
        return {"instrument": self.name, "model": "Numato Lab USB relay module", "firmware": self.firmware,
                "module_id": self.module_id, "channel": self.channel,
                "valve": "normally closed (open while the relay is energised)"}

    def close(self) -> None:
        self.t.close()


# --- registry -----------------------------------------------------------------------------------

def _spec():
    from typing import Annotated

    from pydantic import Field

    from .interfaces import Stoppable, Valve
    from .registry import STOP_VALVE, DriverSpec, LinkConfig
    from .transport import open_driver

    class NumatoRelayConfig(LinkConfig):
        channel: Annotated[int, Field(ge=0, le=len(RELAY_NAMES) - 1)] = 0   # the relay the valve is wired to

    def build(config, name, deps, env):
        def make(transport):
            return NumatoRelay(transport, config.channel, name=name)

        return open_driver(config, name, make)

    return DriverSpec("numato-relay", NumatoRelayConfig, build, (Valve, Stoppable), simulator="numato-relay",
                      stop_rank=STOP_VALVE,
                      description="Numato Lab USB relay module switching a normally-closed valve (ASCII serial)")


SPEC = _spec()
