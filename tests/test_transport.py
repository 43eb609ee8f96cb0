"""Transports: timeouts raise, partial replies never come back as data, URLs open the right
transport, and pty/TCP/VISA carry bytes both ways."""
import os
import socket
import threading
import time
import tty

import pytest

from capillab.drivers.errors import ConnectionFailed, InstrumentTimeout
from capillab.drivers.transport import SerialTransport, TcpTransport, open_transport


class OneShotServer:
    """Answer every received chunk with ``reply_for(chunk)``."""

    def __init__(self, reply_for):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(1)
        self.port = self.sock.getsockname()[1]
        self.reply_for = reply_for
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        conn, _ = self.sock.accept()
        with conn:
            while True:
                data = conn.recv(1024)
                if not data:
                    return
                conn.sendall(self.reply_for(data))


def test_tcp_round_trip_and_terminator_split_across_packets():
    srv = OneShotServer(lambda d: b"1=2.5" if d.startswith(b"POS") else b"000\n")
    t = open_transport(f"tcp://127.0.0.1:{srv.port}", name="pi")
    assert isinstance(t, TcpTransport)
    t.write(b"POS? 1\n")
    time.sleep(0.05)
    t.write(b"more\n")
    assert t.read_until(b"\n") == b"1=2.5000\n"
    t.close()


def test_tcp_timeout_with_partial_reply_raises_and_discards():
    srv = OneShotServer(lambda d: b"M1,+0.12")
    t = open_transport(f"tcp://127.0.0.1:{srv.port}?timeout=0.2", name="lkg")
    t.write(b"M1\r")
    t0 = time.monotonic()
    with pytest.raises(InstrumentTimeout) as exc:
        t.read_until(b"\r")
    assert 0.15 < time.monotonic() - t0 < 1.0
    assert exc.value.reply == b"M1,+0.12" and exc.value.command == b"M1\r"
    assert "lkg" in str(exc.value) and "M1" in str(exc.value)


def test_read_exact():
    srv = OneShotServer(lambda d: b"\xb1\n")
    t = open_transport(f"tcp://127.0.0.1:{srv.port}")
    t.write(b"\x07")
    assert t.read_exact(2) == b"\xb1\n"


def test_unreachable_tcp_is_connection_failed():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(ConnectionFailed, match=f"127.0.0.1:{port}"):
        open_transport(f"tcp://127.0.0.1:{port}", name="stage")


def test_unknown_scheme():
    with pytest.raises(ConnectionFailed, match="unknown transport scheme"):
        open_transport("usb://1234")


def test_serial_over_pty_and_timeout():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    t = open_transport(f"serial://{path}?baudrate=115200&timeout=0.2", name="lkg")
    assert isinstance(t, SerialTransport)
    t.write(b"M1\r")
    assert os.read(master, 100) == b"M1\r"
    os.write(master, b"M1,+0.00100\r")
    assert t.read_until(b"\r") == b"M1,+0.00100\r"
    os.write(master, b"M1,+0.0")
    with pytest.raises(InstrumentTimeout):
        t.read_until(b"\r")
    t.close()
    os.close(master)
    os.close(slave)


def test_missing_serial_device():
    with pytest.raises(ConnectionFailed, match="cannot open"):
        open_transport("serial:///dev/does-not-exist?baudrate=9600", name="lkg")


def test_visa_socket_resource_via_pyvisa_py():
    srv = OneShotServer(lambda d: b"Agilent Technologies,33220A,0,2.02\n" if d.startswith(b"*IDN?") else b"")
    t = open_transport(f"visa://TCPIP0::127.0.0.1::{srv.port}::SOCKET", name="fgen", timeout=2.0)
    t.write(b"*IDN?\n")
    assert t.read_until(b"\n").startswith(b"Agilent Technologies,33220A")
    t.close()
