"""Scripted transport for transcript tests: ordered (request, reply) pairs pin a driver to
the bytes of the manual. A reply of TIMEOUT makes the next read time out."""
from __future__ import annotations

from capillab.drivers.errors import InstrumentTimeout, StaleReply

TIMEOUT = object()


class ScriptedTransport:
    def __init__(self, steps, name="scripted"):
        self.steps = list(steps)
        self.name = name
        self.timeout = 0.1
        self.idle_timeout = 0.1
        self.last_command = None
        self._pending = b""
        self._timeout_next = False
        self.closed = False

    def write(self, data: bytes) -> None:
        assert self.steps, f"unexpected write {data!r}: the transcript is finished"
        expected, reply = self.steps.pop(0)
        assert data == expected, f"driver wrote {data!r}, the transcript expects {expected!r}"
        self.last_command = data
        if reply is TIMEOUT:
            self._timeout_next = True
        else:
            self._pending += reply

    def _check(self):
        if self._timeout_next:
            self._timeout_next = False
            partial, self._pending = self._pending, b""
            raise InstrumentTimeout(self.name, "no reply", self.last_command, partial)

    def read_until(self, terminator: bytes, *, idle=None, overall=None, on_data=None) -> bytes:
        self._check()
        idx = self._pending.find(terminator)
        if idx < 0:
            raise InstrumentTimeout(self.name, "no terminator", self.last_command, self._pending)
        out, self._pending = self._pending[:idx + len(terminator)], self._pending[idx + len(terminator):]
        return out

    def read_exact(self, n: int, *, idle=None, overall=None, on_data=None) -> bytes:
        self._check()
        out, self._pending = self._pending[:n], self._pending[n:]
        return out

    def flush(self) -> None:
        self._pending = b""

    def check_quiet(self, command=None) -> None:
        """As the real transports: reply bytes left unread before a query are a StaleReply."""
        if self._pending:
            waiting, self._pending = self._pending, b""
            raise StaleReply(self.name, f"{len(waiting)} unasked bytes waiting", command, waiting)

    def close(self) -> None:
        self.closed = True

    def done(self) -> bool:
        return not self.steps and not self._pending
