"""A Numato Lab USB relay module, written from Numato's user guides ("USB Relay Module",
numato.com/docs, section "Command Set") and Numato's sample code, never from the driver.

The module is a CDC serial port. It echoes every byte it receives; a carriage return ends a
command and is echoed followed by a line feed; a command with an answer then sends the answer
and CR LF; every command ends with the prompt ``>``. So ``relay read 0<CR>`` is answered
``relay read 0\\r\\non\\r\\n>`` and ``relay on 0<CR>`` with ``relay on 0\\r\\n>`` (the shape
Numato's sample "adcread.py" slices, and clssn/numato-gpio's mocked module answers). Served:

- ``relay on N``, ``relay off N``: energise, release relay N; ``relay read N``: ``on``/``off``;
- ``relay readall``: the relays as a bit mask in hex, relay 0 the lowest bit (two digits up to
  8 relays, four for 16, eight for 32); ``relay writeall XX``: set them all from such a mask;
- ``reset``: release every relay; ``ver``: ``00000008``; ``id get``: the module ID (``00000000``
  from the factory), ``id set XXXXXXXX`` sets it (eight characters);
- relays 0-9 by their digit, 10-31 by ``A``..``V`` (the 16 and 32 channel modules).

A command the module does not know, or a relay it does not have, is answered by its echo and
the prompt only (assumed: the guides do not say). Commands are case-sensitive lower case as the
guides spell them, relay letters upper or lower case. ``on_change(relay, energised)`` is
called on every change of a relay (the bench wires relay 0 to the humidity box's supply valve).
"""
from __future__ import annotations

import re
import threading
from collections.abc import Callable

RELAY_NAMES = "0123456789ABCDEFGHIJKLMNOPQRSTUV"
FIRMWARE = "00000008"
#: a CDC port ignores the baud rate; Numato's samples open 19200
RELAY_BAUD = 19200


class NumatoRelaySim:
    def __init__(self, relays: int = 4, on_change: Callable[[int, bool], None] | None = None,
                 module_id: str = "00000000"):
        if relays not in (1, 2, 4, 8, 16, 32):
            raise ValueError(f"a Numato USB relay module has 1, 2, 4, 8, 16 or 32 relays, not {relays}")
        self.relays = relays
        self.state = [False] * relays
        self.on_change = on_change
        self.module_id = module_id
        self.lock = threading.Lock()
        self._line = b""
        self.commands: list[str] = []

    def _index(self, name: str) -> int | None:
        i = RELAY_NAMES.find(name.upper()) if len(name) == 1 else -1
        return i if 0 <= i < self.relays else None

    def _set(self, i: int, on: bool) -> None:
        if self.state[i] != on:
            self.state[i] = on
            if self.on_change is not None:
                self.on_change(i, on)

    def _mask_digits(self) -> int:
        return 2 if self.relays <= 8 else (4 if self.relays == 16 else 8)

    def _relay(self, words: list[str]) -> str | None:
        """``relay ...``: the answer line, "" for none, None for a command not understood."""
        if words == ["readall"]:
            mask = sum(1 << i for i, on in enumerate(self.state) if on)
            return f"{mask:0{self._mask_digits()}x}"
        if len(words) == 2 and words[0] == "writeall" and re.fullmatch(r"[0-9a-fA-F]+", words[1]) \
                and len(words[1]) == self._mask_digits():
            mask = int(words[1], 16)
            for i in range(self.relays):
                self._set(i, bool(mask >> i & 1))
            return ""
        if len(words) != 2 or words[0] not in ("on", "off", "read"):
            return None
        i = self._index(words[1])
        if i is None:
            return None
        if words[0] == "read":
            return "on" if self.state[i] else "off"
        self._set(i, words[0] == "on")
        return ""

    def _command(self, text: str) -> str | None:
        self.commands.append(text)
        words = text.split()
        if not words:
            return ""
        if words[0] == "relay":
            return self._relay(words[1:])
        if words == ["ver"]:
            return FIRMWARE
        if words == ["reset"]:
            for i in range(self.relays):
                self._set(i, False)
            return ""
        if words == ["id", "get"]:
            return self.module_id
        if len(words) == 3 and words[:2] == ["id", "set"] and len(words[2]) == 8:
            self.module_id = words[2]
            return ""
        return None

    def feed(self, data: bytes) -> bytes:
        """Bytes from the host -> the module's echo, answers and prompts."""
        out = b""
        with self.lock:
            for byte in data:
                c = bytes([byte])
                if c == b"\n":            # a host's LF after its CR is neither echoed nor a command
                    continue
                if c != b"\r":
                    self._line += c
                    continue
                # the echo goes out with the line (a host that sends whole lines cannot tell)
                line, self._line = self._line, b""
                answer = self._command(line.decode("ascii", "replace").strip())
                out += line + b"\r\n" + (f"{answer}\r\n".encode() if answer else b"") + b">"
        return out

    def energised(self, relay: int = 0) -> bool:
        with self.lock:
            return self.state[relay]
