"""Serve a simulated instrument over a pty pair (serial) or TCP on 127.0.0.1.

An instrument object has ``feed(bytes) -> bytes``: the bytes it sends back for the bytes
it received. Replies go out after a short latency like a real controller's.
"""
from __future__ import annotations

import os
import select
import socket
import threading
import time
import tty


class _Server:
    def __init__(self, instrument, latency: float = 0.0002):
        self.instrument = instrument
        self.latency = latency
        self._stop = threading.Event()
        self.thread: threading.Thread | None = None

    def _respond(self, data: bytes) -> bytes:
        out = self.instrument.feed(data)
        if out and self.latency:
            time.sleep(self.latency)
        return out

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

    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.05)
            if not r:
                continue
            try:
                data = os.read(self.master, 65536)
            except OSError:
                return
            out = self._respond(data)
            if out:
                os.write(self.master, out)

    def stop(self) -> None:
        super().stop()
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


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
            except socket.timeout:
                continue
            except OSError:
                return
            threading.Thread(target=self._client, args=(conn,), daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(0.05)
        with conn:
            while not self._stop.is_set():
                try:
                    data = conn.recv(65536)
                except socket.timeout:
                    continue
                except OSError:
                    return
                if not data:
                    return
                out = self._respond(data)
                if out:
                    try:
                        conn.sendall(out)
                    except OSError:
                        return

    def stop(self) -> None:
        super().stop()
        try:
            self.sock.close()
        except OSError:
            pass
