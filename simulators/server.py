"""Serve a simulated instrument over a pty pair (serial) or TCP.

An instrument object has ``feed(bytes) -> bytes``: the bytes it sends back for the bytes
it received. Replies go out after a short latency like a real controller's.

Faults (simulators/faults.py) are injected here, at the transport, for every instrument
alike: incoming bytes are fed to the instrument one request at a time (split after each CR
or LF, which every simulated instrument buffers itself, so its behaviour is unchanged), and
each reply passes through the server's ``faults`` (a FaultInjector, or None) before it is
sent, delayed, dropped, or replaced by a hang-up or a stall.

An instrument that also talks unprompted (the HMT330's continuous output, ``R``) has
``tick() -> bytes``: between requests, every ``poll`` seconds, the server sends what it returns
(not passed through the faults: they act on replies to requests).

Three ways to serve, one instrument object:

- :class:`PtyServer` and :class:`TcpServer` stand in for hardware (``capillab sim serve``):
  their own threads, real file descriptors, and the wall clock (``time``), deliberately: a
  real driver, a third-party client or a fault proxy talks to them at the computer's pace;
- :class:`LoopbackServer` serves inside the process of an in-process simulated bench (``--sim``,
  ``sim://NAME``, capillab.loopback): no thread, no descriptor; each reply is delivered at a
  time on capillab.clock, after the latency and (for a serial line) the line time of the
  bytes at the instrument's baud rate.
"""
from __future__ import annotations

import contextlib
import ipaddress
import os
import re
import select
import socket
import threading
import time
import tty
from collections import deque

from capillab import clock, loopback

from .faults import FaultInjector

#: where one request ends: after LF, or after a CR not followed by LF (a CR LF is one
#: terminator, so the reply is paired with the request it answers: the SMC100's ``1TP\r\n``)
_SPLIT = re.compile(rb"(?<=\n)|(?<=\r)(?!\n)")


def parse_listen(listen: str) -> tuple[str, int] | str:
    """``tcp://HOST:PORT`` -> (host, port); ``pty`` -> "pty". The host must be explicit
    (``tcp://47003`` and ``tcp://:47003`` would bind every interface): ValueError otherwise."""
    if listen == "pty":
        return "pty"
    if not listen.startswith("tcp://"):
        raise ValueError(f"--listen takes tcp://HOST:PORT or pty, got {listen!r}")
    rest = listen[len("tcp://"):]
    host, colon, p = rest.rpartition(":")
    if not colon or not host:
        raise ValueError(f"--listen {listen!r}: give the host explicitly, e.g. tcp://127.0.0.1:{p or rest or 'PORT'}"
                         " (tcp://0.0.0.0:PORT to serve every interface)")
    if host.startswith("[") or ":" in host:
        raise ValueError(f"--listen {listen!r}: IPv6 addresses are not supported")
    if not re.fullmatch(r"\d{1,5}", p) or int(p) > 65535:
        raise ValueError(f"--listen {listen!r}: bad port {p!r}")
    return host, int(p)


def is_loopback(host: str) -> bool:
    """True if every address ``host`` resolves to is a loopback address."""
    with contextlib.suppress(ValueError):
        return ipaddress.ip_address(host).is_loopback
    try:
        infos = socket.getaddrinfo(host, None, socket.AF_INET)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


class _Server:
    poll = 0.05          # s between looks for input (and for unprompted output)

    def __init__(self, instrument, latency: float = 0.0002):
        self.instrument = instrument
        self.latency = latency
        self.faults: FaultInjector | None = None
        self._stop = threading.Event()
        self.thread: threading.Thread | None = None

    def set_faults(self, specs, name: str | None = None) -> FaultInjector:
        """Arm ``specs`` (strings or FaultSpecs) on this server; the fault clock starts now."""
        inj = FaultInjector.for_instrument(self.instrument, specs, name)
        inj.start()
        self.faults = inj
        return inj

    def _respond(self, data: bytes) -> bytes:
        out = self.instrument.feed(data)
        if out and self.latency:
            time.sleep(self.latency)
        return out

    def _requests(self, data: bytes, pending: bytearray):
        """Yield (request text, reply bytes) per request in ``data``; ``pending`` holds the
        start of a request split across reads (one per connection)."""
        for piece in _SPLIT.split(data):
            if not piece:
                continue
            out = self.instrument.feed(piece)
            pending += piece
            if out or piece[-1:] in (b"\r", b"\n"):
                request = bytes(pending).decode("latin-1").strip()
                del pending[:]
                yield request, out

    def _serve(self, data: bytes, send, hang_up, pending: bytearray) -> bool:
        """Answer ``data``; False when the link must end (closed or stalled)."""
        if self.faults is None:
            out = self._respond(data)
            if out:
                send(out)
            return True
        for request, out in self._requests(data, pending):
            action = self.faults.decide(request, out)
            if action.stall:
                return False
            if action.close:
                hang_up()
                return False
            if action.reply:
                if self.latency:
                    time.sleep(self.latency)
                if action.delay and self._stop.wait(action.delay):
                    return False
                send(action.reply)
        return True

    def _unprompted(self) -> bytes:
        """What the instrument sends unprompted now (its ``tick()``), or nothing."""
        tick = getattr(self.instrument, "tick", None)
        return tick() if tick is not None else b""

    def _stall(self) -> None:
        while not self._stop.wait(0.05):
            pass

    def stop(self) -> None:
        self._stop.set()
        if self.thread is not None:
            self.thread.join(timeout=2)


class PtyServer(_Server):
    """A pty pair; the driver opens ``self.path`` (``/dev/pts/N``) with pyserial."""

    def __init__(self, instrument, latency: float = 0.0002):
        super().__init__(instrument, latency)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.url = f"serial://{self.path}?baudrate=115200"
        self.thread = threading.Thread(target=self._run, daemon=True, name=f"pty {self.path}")
        self.thread.start()

    def _hang_up(self) -> None:
        """Close the master side: the serial port sees a hang-up (reads fail or return EOF)."""
        with contextlib.suppress(OSError):
            os.close(self.master)
        self.master = -1

    def _run(self) -> None:
        # the master is this thread's: it closes it on its way out, so no other thread closes a
        # descriptor this one may still select on (its number could be another file's by then)
        try:
            self._answer()
        finally:
            if self.master != -1:
                with contextlib.suppress(OSError):
                    os.close(self.master)
                self.master = -1

    def _answer(self) -> None:
        pending = bytearray()
        while not self._stop.is_set():
            try:
                r, _, _ = select.select([self.master], [], [], self.poll)
                if r:
                    data = os.read(self.master, 65536)
                    if not self._serve(data, lambda out: os.write(self.master, out), self._hang_up, pending):
                        if self.master != -1:
                            self._stall()
                        return
                out = self._unprompted()
                if out and self.master != -1:
                    os.write(self.master, out)
            except OSError:          # the client side is gone (EIO), or the line was hung up
                return

    def stop(self) -> None:
        # the slave closed first: it ends a write blocked on a full line, so the thread is not
        # waited for in vain; the thread closes the master itself as it leaves
        self._stop.set()
        with contextlib.suppress(OSError):
            os.close(self.slave)
        self.slave = -1
        super().stop()


class TcpServer(_Server):
    """TCP on ``host:port`` (port 0 picks a free one); one instrument, clients in turn."""

    def __init__(self, instrument, host: str = "127.0.0.1", port: int = 0, latency: float = 0.0002):
        super().__init__(instrument, latency)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.listen(4)
        self.host, self.port = self.sock.getsockname()
        self.url = f"tcp://{self.host}:{self.port}"
        self.thread = threading.Thread(target=self._run, daemon=True, name=f"tcp {self.url}")
        self.thread.start()

    def _run(self) -> None:
        self.sock.settimeout(0.05)
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            threading.Thread(target=self._client, args=(conn,), daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(self.poll)
        closed = []
        pending = bytearray()

        def hang_up():
            closed.append(True)
            with contextlib.suppress(OSError):
                conn.shutdown(socket.SHUT_RDWR)

        with conn:
            while not self._stop.is_set():
                if self.faults is not None and self.faults.stalled:
                    self._stall()
                    return
                try:
                    data = conn.recv(65536)
                except TimeoutError:
                    out = self._unprompted()
                    if out:
                        try:
                            conn.sendall(out)
                        except OSError:
                            return
                    continue
                except OSError:
                    return
                if not data:
                    return
                try:
                    ok = self._serve(data, conn.sendall, hang_up, pending)
                except OSError:
                    return
                if not ok:
                    if not closed:
                        self._stall()
                    return

    def stop(self) -> None:
        super().stop()
        with contextlib.suppress(OSError):
            self.sock.close()


class LoopbackServer(_Server):
    """An in-process link (``sim://NAME``): see the module docstring. ``baudrate`` makes it a
    serial line (10 bits a byte, 8N1); ``latency`` is the instrument's answer time."""

    def __init__(self, instrument, latency: float = 0.0002, baudrate: int | None = None,
                 hint: str = "link"):
        super().__init__(instrument, latency)
        self.baudrate = baudrate
        self.lock = threading.RLock()
        self.stopped = False
        self.name = loopback.register(self, hint)
        self.url = f"sim://{self.name}"

    def line_time(self, n: int) -> float:
        return 10.0 * n / self.baudrate if self.baudrate else 0.0

    def connect(self) -> _LoopbackConnection:
        if self.stopped:
            raise loopback.LinkClosed(f"{self.url} is no longer served")
        return _LoopbackConnection(self)

    def stop(self) -> None:
        self.stopped = True
        loopback.unregister(self.name)


class _LoopbackConnection:
    """One driver's connection to a LoopbackServer (a new one after a reconnect, as on TCP)."""

    def __init__(self, server: LoopbackServer):
        self.server = server
        self._queue: deque = deque()       # (time on the clock the bytes arrive, bytes)
        self._pending = bytearray()
        self._last = clock.now()           # the last reply's arrival: replies keep their order
        self.closed = False                # hung up by the instrument
        self.stalled = False

    #: a long reply on a serial line arrives in pieces of this many bytes, each at its line time
    PIECE = 1024

    def _deliver(self, t: float, data: bytes) -> None:
        """Queue ``data`` to arrive by ``t``; on a serial line a long reply streams in, piece by
        piece (a 590 kB LK-G storage download takes 51 s at 115200 baud and keeps an idle timeout
        alive all along)."""
        line_time = self.server.line_time
        t_start = max(t - line_time(len(data)), self._last)
        for i in range(0, len(data), self.PIECE if self.server.baudrate else len(data)):
            piece = data[i:i + self.PIECE] if self.server.baudrate else data
            self._last = max(t_start + line_time(i + len(piece)), self._last)
            self._queue.append((self._last, piece))

    def write(self, data: bytes) -> None:
        srv = self.server
        if self.closed or srv.stopped:
            raise loopback.LinkClosed("the instrument hung up")
        faults = srv.faults
        if self.stalled or (faults is not None and faults.stalled):
            self.stalled = True
            return                          # the instrument no longer reads
        with srv.lock:
            answered = clock.now() + srv.line_time(len(data)) + srv.latency
            if faults is None:
                out = srv.instrument.feed(data)
                if out:
                    self._deliver(answered + srv.line_time(len(out)), out)
                return
            for request, out in srv._requests(data, self._pending):
                action = faults.decide(request, out)
                if action.stall:
                    self.stalled = True
                    return
                if action.close:
                    self.closed = True
                    return
                if action.reply:
                    self._deliver(answered + action.delay + srv.line_time(len(action.reply)),
                                  action.reply)

    def read(self, deadline: float) -> bytes | None:
        srv = self.server
        tick = getattr(srv.instrument, "tick", None)
        while True:
            if self._queue and self._queue[0][0] <= deadline:
                t, data = self._queue.popleft()
                clock.sleep_until(t)
                return data
            if self.closed or srv.stopped:
                raise loopback.LinkClosed("the instrument hung up")
            if tick is None or self.stalled:
                clock.sleep_until(deadline)
                return None
            # unprompted output, looked at every ``poll`` s as the served loop does
            clock.sleep_until(min(deadline, clock.now() + srv.poll))
            with srv.lock:
                out = tick()
            if out:
                return out
            if clock.now() >= deadline:
                return None

    def close(self) -> None:
        self._queue.clear()


def serve_serial(instrument, host: str | None, baudrate: int = 115200, poll: float | None = None):
    """A serial instrument: on a pty pair (served, wall clock) or, with ``host`` None,
    in-process at ``baudrate`` (LoopbackServer). ``poll``: how often unprompted output is
    looked at (the default ``_Server.poll``)."""
    if host is None:
        server = LoopbackServer(instrument, baudrate=baudrate, hint=type(instrument).__name__)
    else:
        server = PtyServer(instrument)
        server.url = f"serial://{server.path}?baudrate={baudrate}"
    if poll is not None:
        server.poll = poll
    return server


def serve_tcp(instrument, host: str | None, port: int = 0):
    """A network instrument: TCP on ``host`` (served, wall clock) or, with ``host`` None,
    in-process (LoopbackServer)."""
    if host is None:
        return LoopbackServer(instrument, hint=type(instrument).__name__)
    return TcpServer(instrument, host=host, port=port)
