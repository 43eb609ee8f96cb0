"""Byte transports opened from a resource URL.

    serial:///dev/ttyUSB0?baudrate=115200      pyserial (device path or pty)
    serial+socket://127.0.0.1:4000              pyserial's socket:// handler
    tcp://127.0.0.1:50000                       raw TCP socket
    visa://TCPIP0::127.0.0.1::5025::SOCKET      pyvisa with the pyvisa-py backend

A timeout raises InstrumentTimeout; a partial reply is never returned as data.
"""
from __future__ import annotations

import socket
import time
from typing import Protocol
from urllib.parse import parse_qs, urlparse

from .errors import ConnectionFailed, InstrumentTimeout


class Transport(Protocol):
    name: str
    timeout: float

    def write(self, data: bytes) -> None: ...
    def read_until(self, terminator: bytes) -> bytes: ...
    def read_exact(self, n: int) -> bytes: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...


class _Buffered:
    """read_until / read_exact on top of a raw ``_recv(max_bytes, deadline)``."""

    def __init__(self, name: str, timeout: float):
        self.name = name
        self.timeout = timeout
        self._buf = bytearray()
        self.last_command: bytes | None = None

    def _recv(self, deadline: float) -> bytes:
        raise NotImplementedError

    def read_until(self, terminator: bytes) -> bytes:
        deadline = time.monotonic() + self.timeout
        while True:
            idx = self._buf.find(terminator)
            if idx >= 0:
                end = idx + len(terminator)
                out = bytes(self._buf[:end])
                del self._buf[:end]
                return out
            chunk = self._recv(deadline)
            if chunk is None:
                partial = bytes(self._buf)
                self._buf.clear()
                raise InstrumentTimeout(self.name, f"no reply ending in {terminator!r} within "
                                        f"{self.timeout:g} s", self.last_command, partial)
            self._buf += chunk

    def read_exact(self, n: int) -> bytes:
        deadline = time.monotonic() + self.timeout
        while len(self._buf) < n:
            chunk = self._recv(deadline)
            if chunk is None:
                partial = bytes(self._buf)
                self._buf.clear()
                raise InstrumentTimeout(self.name, f"expected {n} bytes within {self.timeout:g} s",
                                        self.last_command, partial)
            self._buf += chunk
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def flush(self) -> None:
        """Discard anything already received (stale replies)."""
        self._buf.clear()
        deadline = time.monotonic() + 0.01
        while (chunk := self._recv(deadline)) is not None:
            if not chunk:
                break


class TcpTransport(_Buffered):
    def __init__(self, host: str, port: int, timeout: float = 1.0, name: str = "tcp"):
        super().__init__(name or f"tcp://{host}:{port}", timeout)
        try:
            self._sock = socket.create_connection((host, port), timeout=max(timeout, 1.0))
        except OSError as exc:
            raise ConnectionFailed(self.name, f"cannot connect to tcp://{host}:{port}: {exc}") from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def write(self, data: bytes) -> None:
        self.last_command = data
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise ConnectionFailed(self.name, f"connection lost: {exc}", data) from None

    def _recv(self, deadline: float):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None
        self._sock.settimeout(remaining)
        try:
            chunk = self._sock.recv(65536)
        except socket.timeout:
            return None
        except OSError as exc:
            raise ConnectionFailed(self.name, f"connection lost: {exc}", self.last_command) from None
        if not chunk:
            raise ConnectionFailed(self.name, "connection closed by the instrument",
                                   self.last_command, bytes(self._buf))
        return chunk

    def close(self) -> None:
        try:
            self._sock.close()
        except OSError:
            pass


class SerialTransport(_Buffered):
    def __init__(self, url: str, timeout: float = 1.0, name: str = "serial", **settings):
        import serial

        super().__init__(name, timeout)
        try:
            self._port = serial.serial_for_url(url, timeout=0.0, **settings)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise ConnectionFailed(self.name, f"cannot open {url}: {exc}") from None

    def write(self, data: bytes) -> None:
        import serial

        self.last_command = data
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as exc:
            raise ConnectionFailed(self.name, f"port lost: {exc}", data) from None

    def _recv(self, deadline: float):
        import serial

        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._port.timeout = min(remaining, 0.05)
            try:
                chunk = self._port.read(max(1, self._port.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise ConnectionFailed(self.name, f"port lost: {exc}", self.last_command) from None
            if chunk:
                return chunk

    def close(self) -> None:
        self._port.close()


class VisaTransport(_Buffered):
    """pyvisa resource (pyvisa-py backend by default), byte-level reads."""

    def __init__(self, resource: str, timeout: float = 1.0, name: str = "visa", backend: str = "@py"):
        import pyvisa

        super().__init__(name, timeout)
        try:
            self._rm = pyvisa.ResourceManager(backend)
            self._res = self._rm.open_resource(resource, open_timeout=int(timeout * 1000))
        except Exception as exc:  # pyvisa raises many unrelated types for an unreachable resource
            raise ConnectionFailed(self.name, f"cannot open VISA resource {resource}: {exc}") from None
        self._res.timeout = 50
        self._res.read_termination = None

    def write(self, data: bytes) -> None:
        self.last_command = data
        try:
            self._res.write_raw(data)
        except Exception as exc:
            raise ConnectionFailed(self.name, f"VISA write failed: {exc}", data) from None

    def _recv(self, deadline: float):
        import pyvisa

        while time.monotonic() < deadline:
            try:
                return self._res.read_bytes(1, break_on_termchar=False)
            except pyvisa.errors.VisaIOError as exc:
                if exc.error_code == pyvisa.constants.StatusCode.error_timeout:
                    continue
                raise ConnectionFailed(self.name, f"VISA read failed: {exc}", self.last_command) from None
        return None

    def close(self) -> None:
        self._res.close()


def open_transport(url: str, name: str = "", timeout: float = 1.0) -> Transport:
    """Open the transport that ``url`` names (see module docstring)."""
    parsed = urlparse(url)
    scheme = parsed.scheme.lower()
    query = {k: v[-1] for k, v in parse_qs(parsed.query).items()}
    timeout = float(query.pop("timeout", timeout))
    name = name or url
    if scheme == "tcp":
        if not parsed.hostname or not parsed.port:
            raise ConnectionFailed(name, f"tcp URL needs host and port: {url}")
        return TcpTransport(parsed.hostname, parsed.port, timeout, name)
    if scheme == "serial":
        settings = {}
        if "baudrate" in query:
            settings["baudrate"] = int(query.pop("baudrate"))
        for key in ("bytesize", "stopbits"):
            if key in query:
                settings[key] = int(query.pop(key))
        if "parity" in query:
            settings["parity"] = query.pop("parity")
        return SerialTransport(parsed.path, timeout, name, **settings)
    if scheme == "serial+socket":
        return SerialTransport(f"socket://{parsed.netloc}", timeout, name)
    if scheme == "visa":
        return VisaTransport(url[len("visa://"):], timeout, name)
    raise ConnectionFailed(name, f"unknown transport scheme {scheme!r} in {url!r} "
                           "(serial, serial+socket, tcp, visa)")
