"""In-process links: a simulated instrument served inside this interpreter and reached by a
driver through the transport URL ``sim://NAME``.

The bytes are the instrument's real wire protocol, byte for byte; only the pty or the socket
is gone, and with them the wall clock: each reply is delivered at a time on the clock in force
(``capillab.clock``), after the instrument's modelled latency and line time. The simulated
side registers an endpoint here (``simulators.server.LoopbackServer``); the driver side opens
it (``drivers.transport.LoopbackTransport``). Neither imports the other: this module is the
meeting point, and :class:`Endpoint` / :class:`Connection` are the whole contract.
"""
from __future__ import annotations

import itertools
import threading
from typing import Protocol


class LinkClosed(Exception):
    """The simulated instrument hung up (a ``close`` fault, or its bench stopped)."""


class Connection(Protocol):
    def write(self, data: bytes) -> None: ...
    def read(self, deadline: float) -> bytes | None:
        """The next chunk of reply bytes, waiting on the clock until ``deadline`` at most;
        None when nothing arrived by then. Raises LinkClosed when the instrument hung up."""
    def close(self) -> None: ...


class Endpoint(Protocol):
    def connect(self) -> Connection: ...


_lock = threading.Lock()
_endpoints: dict[str, Endpoint] = {}
_numbers = itertools.count(1)


def register(endpoint: Endpoint, hint: str = "link") -> str:
    """Register ``endpoint`` under a new name (``hint`` plus a number); returns the name."""
    with _lock:
        name = f"{hint}-{next(_numbers)}"
        _endpoints[name] = endpoint
    return name


def unregister(name: str) -> None:
    with _lock:
        _endpoints.pop(name, None)


def connect(name: str) -> Connection:
    """A new connection to the endpoint ``name``; LinkClosed when nothing serves it."""
    with _lock:
        endpoint = _endpoints.get(name)
    if endpoint is None:
        raise LinkClosed(f"no simulated instrument is served at sim://{name} "
                         "(sim:// links exist only inside the process of an in-process simulated bench)")
    return endpoint.connect()
