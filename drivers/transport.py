"""Byte transports opened from a resource URL.

    serial:///dev/ttyUSB0?baudrate=115200      pyserial (device path or pty)
    serial://COM3?baudrate=9600&parity=E       a Windows port (``serial:///COM3`` works too)
    serial+socket://127.0.0.1:4000              pyserial's socket:// handler
    tcp://127.0.0.1:50000                       raw TCP socket
    visa://TCPIP0::127.0.0.1::5025::SOCKET      pyvisa with the pyvisa-py backend
    visa://ASRL1::INSTR?backend=dmm.yaml@sim    pyvisa with the pyvisa-sim backend and its YAML
    sim://stage-3                               an in-process simulated instrument (capillab.loopback)

Query keys (anything else is a TransportConfigError naming the key):

    timeout        overall limit for one reply, s (every scheme)
    idle_timeout   longest silence between two received chunks, s (every scheme; default: timeout)
    baudrate, bytesize (5-8), parity (N/E/O/M/S), stopbits (1, 1.5, 2), rtscts, xonxoff (0/1)
                   serial only; the names and values are pyserial's ``serial.Serial`` arguments
    backend        visa only: the pyvisa backend, as ``pyvisa.ResourceManager`` takes it
                   (what QCoDeS calls ``visalib`` and PyMeasure ``visa_library``): ``@py``
                   (pyvisa-py, the default), ``@ivi`` (the installed VISA library), ``@sim``
                   (pyvisa-sim's own default.yaml) or ``FILE.yaml@sim`` (pyvisa-sim with that
                   YAML; a relative path is taken from the working directory, and the file must
                   exist when the transport opens). The resource names one of the YAML's
                   ``resources``. pyvisa-sim must be installed (test extra).

A timeout raises InstrumentTimeout; a partial reply is never returned as data. Every limit is
measured on ``capillab.clock``: the wall clock on a real bench, simulated time in-process.

No stale replies (docs/design.md section 8, issue 24): a request-reply driver calls
``check_quiet(command)`` before it sends a query. Whatever has arrived by then was not asked
for (a duplicated reply, a reply that came after its timeout, a second line): it is a
StaleReply naming the instrument, the command about to be sent and the bytes, never the next
answer. A stop path, which must go out whatever happened before, calls ``flush()`` instead.
"""
from __future__ import annotations

import contextlib
import os
import re
import socket
from collections.abc import Callable
from typing import Protocol
from urllib.parse import parse_qsl, urlparse

from capillab import clock, loopback

from .errors import ConnectionFailed, InstrumentTimeout, StaleReply


class TransportConfigError(ValueError):
    """A transport URL or setting that cannot be right (unknown key, bad value); raised before
    anything is opened."""


class Transport(Protocol):
    name: str
    timeout: float
    idle_timeout: float

    @property
    def last_command(self) -> bytes | None: ...   # read by drivers for their error messages

    def write(self, data: bytes) -> None: ...
    def read_until(self, terminator: bytes, *, idle: float | None = None,
                   overall: float | None = None, on_data=None) -> bytes: ...
    def read_exact(self, n: int) -> bytes: ...
    def flush(self) -> None: ...
    def check_quiet(self, command: bytes | None = None) -> None: ...
    def close(self) -> None: ...


class _Buffered:
    """read_until / read_exact on top of a raw ``_recv(deadline)``.

    Two limits, as PIPython's reader and Keyence storage users (a 65,536-point ``AO`` reply
    is about 590 kB, some 51 s at 115200 baud) need them:

    - ``idle_timeout`` is the longest silence allowed. It restarts whenever bytes arrive, so
      a long reply that keeps flowing never times out on it.
    - ``timeout`` caps one whole reply. A long download passes its own overall limit,
      derived from its size and the baud rate.
    """

    def __init__(self, name: str, timeout: float):
        self.name = name
        self.timeout = timeout
        self.idle_timeout = timeout
        self._buf = bytearray()
        self.last_command: bytes | None = None

    def _recv(self, deadline: float) -> bytes:
        raise NotImplementedError

    def _limits(self, idle: float | None, overall: float | None) -> tuple[float, float]:
        idle = min(self.idle_timeout, self.timeout) if idle is None else float(idle)
        overall = self.timeout if overall is None else float(overall)
        return idle, max(overall, idle)

    def _wait(self, what: Callable[[], bool], idle: float, overall: float, on_data) -> None:
        """Receive into the buffer until ``what`` holds; raise InstrumentTimeout on either limit."""
        start = clock.now()
        end = start + overall
        last = start
        while not what():
            deadline = min(last + idle, end)
            chunk = self._recv(deadline)
            if chunk is None:
                partial = bytes(self._buf)
                self._buf.clear()
                now = clock.now()
                if now >= end - 1e-6 and now - last < idle:
                    why = (f"reply not complete within the overall limit of {overall:g} s "
                           f"({len(partial)} bytes received)")
                else:
                    why = f"no bytes for {idle:g} s (idle timeout; {len(partial)} bytes received)"
                raise InstrumentTimeout(self.name, why, self.last_command, _excerpt(partial))
            if chunk:
                last = clock.now()
                self._buf += chunk
                if on_data is not None:
                    on_data(chunk)

    def read_until(self, terminator: bytes, *, idle: float | None = None,
                   overall: float | None = None, on_data=None) -> bytes:
        """Bytes up to and including ``terminator``.

        ``idle``: the longest silence (default ``self.idle_timeout``), restarted by every byte;
        ``overall``: the limit for the whole reply (default ``self.timeout``);
        ``on_data(chunk)`` is called as bytes arrive (progress of a long reply).
        """
        idle, overall = self._limits(idle, overall)
        found = [-1]
        scanned = [0]

        def complete() -> bool:
            # search only the new bytes (plus a terminator's overlap): a 10 MB reply stays linear
            start = max(0, scanned[0] - len(terminator) + 1)
            found[0] = self._buf.find(terminator, start)
            scanned[0] = len(self._buf)
            return found[0] >= 0

        self._wait(complete, idle, overall, on_data)
        end = found[0] + len(terminator)
        out = bytes(self._buf[:end])
        del self._buf[:end]
        return out

    def read_exact(self, n: int, *, idle: float | None = None, overall: float | None = None,
                   on_data=None) -> bytes:
        idle, overall = self._limits(idle, overall)
        self._wait(lambda: len(self._buf) >= n, idle, overall, on_data)
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def flush(self) -> None:
        """Discard anything already received (stale replies)."""
        self._buf.clear()
        deadline = clock.now() + 0.01
        while (chunk := self._recv(deadline)) is not None:
            if not chunk:
                break

    def _arrived(self) -> bytes:
        """What has arrived and not been read, without waiting (each transport its own way)."""
        return b""

    def check_quiet(self, command: bytes | None = None) -> None:
        """Before a query: nothing may be waiting. Bytes that arrived unasked raise StaleReply
        (instrument, the ``command`` about to be sent, the bytes) and are discarded."""
        waiting = bytes(self._buf) + self._arrived()
        if waiting:
            self._buf.clear()
            raise StaleReply(self.name, f"{len(waiting)} unasked bytes waiting on the link before "
                             "the query (a duplicated, late or stale reply)", command, _excerpt(waiting))


def _limits(name: str, timeout: float, idle_timeout: float | None) -> tuple[float, float]:
    """Check the overall and idle limits (s); an unset idle limit equals the overall one."""
    idle = timeout if idle_timeout is None else idle_timeout
    for key, value in (("timeout", timeout), ("idle_timeout", idle)):
        if not (isinstance(value, (int, float)) and value > 0 and value != float("inf")):
            raise TransportConfigError(f"{name}: {key} must be a positive number of seconds, got {value!r}")
    return float(timeout), float(idle)


def _excerpt(data: bytes, keep: int = 200) -> bytes:
    """A partial reply short enough for an error message (head ... tail)."""
    if len(data) <= 2 * keep:
        return data
    return data[:keep] + b" ... " + data[-keep:]


class TcpTransport(_Buffered):
    """Raw TCP. ``timeout`` is the overall limit for one reply, ``idle_timeout`` the longest
    silence between two received chunks (default: ``timeout``)."""

    def __init__(self, host: str, port: int, timeout: float = 1.0, name: str = "tcp",
                 idle_timeout: float | None = None):
        timeout, idle = _limits(name or "tcp", timeout, idle_timeout)
        super().__init__(name or f"tcp://{host}:{port}", timeout)
        self.idle_timeout = idle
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
        remaining = deadline - clock.now()
        if remaining <= 0:
            return None
        self._sock.settimeout(remaining)
        try:
            chunk = self._sock.recv(65536)
        except TimeoutError:
            return None
        except OSError as exc:
            raise ConnectionFailed(self.name, f"connection lost: {exc}", self.last_command) from None
        if not chunk:
            raise ConnectionFailed(self.name, "connection closed by the instrument",
                                   self.last_command, bytes(self._buf))
        return chunk

    def _arrived(self) -> bytes:
        import select

        out = bytearray()
        try:
            while select.select([self._sock], [], [], 0)[0]:
                chunk = self._sock.recv(65536)
                if not chunk:          # closed: the next read says so
                    break
                out += chunk
        except OSError:
            pass
        return bytes(out)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()


#: pyserial ``serial.Serial`` settings a serial URL may carry, with their parsers
SERIAL_SETTINGS = ("baudrate", "bytesize", "parity", "stopbits", "rtscts", "xonxoff")


class SerialTransport(_Buffered):
    """pyserial port (``serial_for_url``: a device path, ``COM3``, or a pyserial URL handler).
    ``settings`` are pyserial's own arguments (baudrate, bytesize, parity, stopbits, rtscts,
    xonxoff); anything else is a TransportConfigError before the port is opened."""

    def __init__(self, url: str, timeout: float = 1.0, name: str = "serial",
                 idle_timeout: float | None = None, **settings):
        import serial

        unknown = sorted(set(settings) - set(SERIAL_SETTINGS))
        if unknown:
            raise TransportConfigError(f"{name}: unknown serial setting {unknown[0]!r} "
                                       f"(known: {', '.join(SERIAL_SETTINGS)})")
        timeout, idle = _limits(name, timeout, idle_timeout)
        super().__init__(name, timeout)
        self.idle_timeout = idle
        self.settings = dict(settings)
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
            remaining = deadline - clock.now()
            if remaining <= 0:
                return None
            try:     # setting the timeout reconfigures the port: a hung-up pty fails here too
                self._port.timeout = min(remaining, 0.05)
                chunk = self._port.read(max(1, self._port.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise ConnectionFailed(self.name, f"port lost: {exc}", self.last_command) from None
            if chunk:
                return chunk

    def _arrived(self) -> bytes:
        import serial

        try:
            n = self._port.in_waiting
            return self._port.read(n) if n else b""
        except (serial.SerialException, OSError):
            return b""            # a lost port: the query that follows says so

    def close(self) -> None:
        from serial.urlhandler import protocol_socket

        # pyserial keeps a socket:// port's socket in a private attribute (set by its open; the
        # type stubs do not declare it)
        port = self._port
        sock = (port._socket if isinstance(port, protocol_socket.Serial)   # pyright: ignore[reportAttributeAccessIssue]
                else None)
        if isinstance(sock, socket.socket):
            # pyserial's socket:// close (protocol_socket.Serial.close, pyserial 3.5) sleeps
            # 0.3 s "in case of quick reconnects"; the reconnects here keep their own waits, and
            # reopening a lost link to stop it must not lose that time on every close
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                sock.close()
            port.is_open = False        # pyserial's own close, and every read, check this first
            return
        self._port.close()


class LoopbackTransport(_Buffered):
    """An in-process simulated instrument (``sim://NAME``, capillab.loopback): the same bytes
    as over a pty or a socket, each reply arriving at its time on the clock."""

    def __init__(self, target: str, timeout: float = 1.0, name: str = "sim",
                 idle_timeout: float | None = None):
        timeout, idle = _limits(name, timeout, idle_timeout)
        super().__init__(name, timeout)
        self.idle_timeout = idle
        try:
            self._link = loopback.connect(target)
        except loopback.LinkClosed as exc:
            raise ConnectionFailed(self.name, str(exc)) from None

    def write(self, data: bytes) -> None:
        self.last_command = data
        try:
            self._link.write(data)
        except loopback.LinkClosed as exc:
            raise ConnectionFailed(self.name, f"connection lost: {exc}", data) from None

    def _recv(self, deadline: float):
        try:
            return self._link.read(deadline)
        except loopback.LinkClosed as exc:
            raise ConnectionFailed(self.name, f"connection closed by the instrument ({exc})",
                                   self.last_command, bytes(self._buf)) from None

    def flush(self) -> None:
        """Discard what has arrived by now (nothing is in flight on an in-process link but
        what the clock has not reached)."""
        self._buf.clear()
        self._arrived()

    def _arrived(self) -> bytes:
        """What has arrived by ``clock.now()``: a duplicate sent right behind its reply counts,
        a reply still on its way does not."""
        out = bytearray()
        try:
            while chunk := self._link.read(clock.now()):
                out += chunk
        except loopback.LinkClosed:
            pass                     # the query that follows says so
        return bytes(out)

    def close(self) -> None:
        self._link.close()


class VisaTransport(_Buffered):
    """pyvisa resource (pyvisa-py backend by default; ``backend`` as ResourceManager takes it,
    e.g. ``dmm.yaml@sim`` for pyvisa-sim), byte-level reads."""

    def __init__(self, resource: str, timeout: float = 1.0, name: str = "visa", backend: str = "@py",
                 idle_timeout: float | None = None):
        import pyvisa
        from pyvisa.resources import MessageBasedResource

        timeout, idle = _limits(name, timeout, idle_timeout)
        super().__init__(name, timeout)
        self.idle_timeout = idle
        try:
            self._rm = pyvisa.ResourceManager(backend)
            res = self._rm.open_resource(resource, open_timeout=int(timeout * 1000))
        except Exception as exc:  # pyvisa raises many unrelated types for an unreachable resource
            raise ConnectionFailed(self.name, f"cannot open VISA resource {resource}: {exc}") from None
        # byte-level reads and writes exist only on message-based resources (INSTR, SOCKET);
        # a register-based one (MEMACC, BACKPLANE) cannot carry a text protocol
        if not isinstance(res, MessageBasedResource):
            res.close()
            raise ConnectionFailed(self.name, f"VISA resource {resource} is not message-based")
        self._res = res
        self._res.timeout = 50
        self._res.read_termination = None

    def write(self, data: bytes) -> None:
        self.last_command = data
        try:
            self._res.write_raw(data)
        except Exception as exc:
            raise ConnectionFailed(self.name, f"VISA write failed: {exc}", data) from None

    def _recv(self, deadline: float):
        from pyvisa.constants import StatusCode
        from pyvisa.errors import VisaIOError

        while clock.now() < deadline:
            try:
                return self._res.read_bytes(1, break_on_termchar=False)
            except VisaIOError as exc:
                if exc.error_code == StatusCode.error_timeout:
                    continue
                raise ConnectionFailed(self.name, f"VISA read failed: {exc}", self.last_command) from None
        return None

    def _arrived(self) -> bytes:
        from pyvisa.resources import SerialInstrument

        # only a serial session can say what is buffered (VI_ATTR_ASRL_AVAIL_NUM): no check
        # on the others
        if not isinstance(self._res, SerialInstrument):
            return b""
        try:
            n = self._res.bytes_in_buffer
            return self._res.read_bytes(n, break_on_termchar=False) if n else b""
        except Exception:   # not every pyvisa session can say what is buffered: no check there
            return b""

    def close(self) -> None:
        self._res.close()


_COMMON_KEYS = ("timeout", "idle_timeout")
VISA_SETTINGS = ("backend",)
_BACKEND = re.compile(r"^(?P<path>.*)@(?P<lib>py|sim|ivi)$")


def visa_backend(url: str, text: str) -> str:
    """Check a ``backend=`` value: ``@py``, ``@ivi``, ``@sim`` or ``PATH.yaml@sim``."""
    m = _BACKEND.match(text.strip())
    if not m:
        raise TransportConfigError(f"{url}: backend={text!r} is not @py, @ivi, @sim or FILE.yaml@sim")
    if m.group("path") and m.group("lib") != "sim":
        raise TransportConfigError(f"{url}: backend={text!r}: only the @sim backend takes a file")
    if m.group("path") and not m.group("path").lower().endswith((".yaml", ".yml")):
        raise TransportConfigError(f"{url}: backend={text!r}: pyvisa-sim takes a .yaml file")
    return text.strip()
_WINDOWS_PORT = re.compile(r"^/?(COM\d+)$", re.IGNORECASE)


def _seconds(url: str, key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise TransportConfigError(f"{url}: {key}={text!r} is not a number of seconds") from None
    return value


def _serial_value(url: str, key: str, text: str):
    """Parse one pyserial setting from its URL text; bad values name the key."""
    t = text.strip()
    try:
        if key == "baudrate":
            value = int(t)
            if value <= 0:
                raise ValueError
            return value
        if key == "bytesize":
            value = int(t)
            if value not in (5, 6, 7, 8):
                raise ValueError
            return value
        if key == "stopbits":
            value = float(t)
            if value not in (1.0, 1.5, 2.0):
                raise ValueError
            return int(value) if value in (1.0, 2.0) else 1.5
        if key == "parity":
            value = t.upper()[:1]
            if t.upper() not in ("N", "E", "O", "M", "S", "NONE", "EVEN", "ODD", "MARK", "SPACE"):
                raise ValueError
            return value
        if key in ("rtscts", "xonxoff"):
            low = t.lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError
    except ValueError:
        raise TransportConfigError(f"{url}: bad value {key}={text!r}") from None
    raise TransportConfigError(f"{url}: unknown query key {key!r}")


def serial_port(url: str, netloc: str, path: str) -> str:
    """The port pyserial opens for ``serial://`` + netloc + path: ``serial://COM3`` and
    ``serial:///COM3`` give ``COM3`` (Windows); ``serial:///dev/ttyUSB0`` gives the path."""
    if netloc and not path:
        port = netloc
    elif not netloc and path:
        port = path
    else:
        raise TransportConfigError(f"{url}: a serial URL names one port: serial:///dev/ttyUSB0 or "
                                   "serial://COM3")
    m = _WINDOWS_PORT.match(port)
    return m.group(1).upper() if m else port


def parse_url(url: str) -> dict:
    """Split a transport URL into ``scheme``, ``target`` and checked ``settings`` (timeouts
    included); an unknown query key or a bad value is a TransportConfigError."""
    parsed = urlparse(url)
    scheme = parsed.scheme.lower()
    pairs = parse_qsl(parsed.query, keep_blank_values=True)
    allowed = _COMMON_KEYS + (SERIAL_SETTINGS if scheme == "serial" else
                              VISA_SETTINGS if scheme == "visa" else ())
    query: dict[str, str] = {}
    for key, value in pairs:
        if key not in allowed:
            raise TransportConfigError(f"{url}: unknown query key {key!r} for {scheme or 'this'}:// "
                                       f"(known: {', '.join(allowed)})")
        if key in query:
            raise TransportConfigError(f"{url}: query key {key!r} given twice")
        query[key] = value
    out: dict = {"scheme": scheme, "settings": {}}
    for key in _COMMON_KEYS:
        if key in query:
            out[key] = _seconds(url, key, query.pop(key))
    if scheme == "serial":
        out["target"] = serial_port(url, parsed.netloc, parsed.path)
        out["settings"] = {k: _serial_value(url, k, v) for k, v in query.items()}
    elif scheme == "tcp":
        try:
            out["target"] = (parsed.hostname, parsed.port)
        except ValueError:
            raise TransportConfigError(f"{url}: the port is not a number") from None
    elif scheme == "serial+socket":
        out["target"] = f"socket://{parsed.netloc}"
    elif scheme == "visa":
        out["target"] = url[len("visa://"):].split("?", 1)[0]
        if "backend" in query:
            out["settings"] = {"backend": visa_backend(url, query.pop("backend"))}
    elif scheme == "sim":
        out["target"] = parsed.netloc + parsed.path
    else:
        out["target"] = None
    return out


def open_driver(config, name: str, make):
    """A driver on a fresh link to ``config.url`` (``config.timeout``): ``make(transport)``,
    the link closed again when the driver cannot be made (a wrong answer to its identity
    query, say), so a failed open leaves no port held."""
    transport = open_transport(config.url, name=name, timeout=config.timeout)
    try:
        return make(transport)
    except Exception:
        transport.close()
        raise


def open_transport(url: str, name: str = "", timeout: float = 1.0,
                   idle_timeout: float | None = None) -> Transport:
    """Open the transport that ``url`` names (see module docstring). ``timeout`` (overall limit
    for one reply) and ``idle_timeout`` (longest silence between chunks) are defaults the URL's
    own ``timeout`` / ``idle_timeout`` keys override."""
    name = name or url
    p = parse_url(url)
    scheme = p["scheme"]
    timeout = p.get("timeout", timeout)
    idle_timeout = p.get("idle_timeout", idle_timeout)
    if scheme == "tcp":
        host, port = p["target"]
        if not host or not port:
            raise ConnectionFailed(name, f"tcp URL needs host and port: {url}")
        return TcpTransport(host, port, timeout, name, idle_timeout=idle_timeout)
    if scheme == "serial":
        return SerialTransport(p["target"], timeout, name, idle_timeout=idle_timeout, **p["settings"])
    if scheme == "serial+socket":
        return SerialTransport(p["target"], timeout, name, idle_timeout=idle_timeout)
    if scheme == "visa":
        backend = p["settings"].get("backend", "@py")
        path = backend.rpartition("@")[0]
        if path and not os.path.isfile(path):
            raise ConnectionFailed(name, f"pyvisa-sim file {path!r} (backend of {url}) does not exist")
        return VisaTransport(p["target"], timeout, name, backend=backend, idle_timeout=idle_timeout)
    if scheme == "sim":
        return LoopbackTransport(p["target"], timeout, name, idle_timeout=idle_timeout)
    raise ConnectionFailed(name, f"unknown transport scheme {scheme!r} in {url!r} "
                           "(serial, serial+socket, tcp, visa, sim)")
