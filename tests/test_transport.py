"""Transports: timeouts raise, partial replies never come back as data, URLs open the right
transport, and pty/TCP/VISA carry bytes both ways."""
import os
import socket
import threading
import time
import tty

import pytest

from capillab.drivers.errors import ConnectionFailed, InstrumentTimeout
from capillab.drivers.transport import (
    SerialTransport,
    TcpTransport,
    TransportConfigError,
    open_transport,
)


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


def test_serial_over_a_socket_hangs_up_on_close_and_opens_again():
    """``serial+socket://`` (pyserial's socket handler): the close hangs up the connection
    itself (the peer reads EOF), without pyserial's reconnect sleep, and the URL opens again."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(2)
    hung_up = [threading.Event(), threading.Event()]

    def serve():
        for ended in hung_up:
            conn, _ = srv.accept()
            with conn:
                while data := conn.recv(1024):
                    conn.sendall(b"A +0.40\r" if data == b"A\r" else b"?\r")
            ended.set()
    threading.Thread(target=serve, daemon=True).start()
    try:
        for ended in hung_up:
            t = open_transport(f"serial+socket://127.0.0.1:{srv.getsockname()[1]}", name="mfc", timeout=2.0)
            assert isinstance(t, SerialTransport)
            t.write(b"A\r")
            assert t.read_until(b"\r") == b"A +0.40\r"
            t.close()
            assert ended.wait(5) and not t._port.is_open
    finally:
        srv.close()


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


# --- URL parsing (issue 12 item 9) -------------------------------------------------------------

class RecordingPort:
    """Stands in for pyserial's port object; records what serial_for_url was given."""
    opened = []

    def __init__(self, url, **kwargs):
        RecordingPort.opened.append((url, kwargs))
        self.timeout = kwargs.get("timeout")
        self.in_waiting = 0

    def close(self):
        pass


@pytest.fixture
def fake_serial(monkeypatch):
    import serial

    RecordingPort.opened = []
    monkeypatch.setattr(serial, "serial_for_url", RecordingPort)
    return RecordingPort.opened


@pytest.mark.parametrize("url", ["serial://COM3", "serial:///COM3", "serial://com3?baudrate=9600"])
def test_windows_com_ports_reach_pyserial_as_com3(fake_serial, url):
    """pyserial API (pyserial.readthedocs.io, pyserial_api.html, class serial.Serial): the port
    is a device name, "e.g. /dev/ttyUSB0 on GNU/Linux or COM3 on Windows"."""
    t = open_transport(url, name="lkg")
    assert fake_serial[-1][0] == "COM3"
    assert isinstance(t, SerialTransport)


def test_linux_device_path_is_kept(fake_serial):
    open_transport("serial:///dev/ttyUSB0", name="lkg")
    assert fake_serial[-1][0] == "/dev/ttyUSB0"


def test_pyserial_settings_from_the_url(fake_serial):
    """pyserial API, serial.Serial(port, baudrate, bytesize, parity, stopbits, timeout, xonxoff,
    rtscts): every one of them can be given in the URL, with pyserial's own values."""
    t = open_transport("serial://COM4?baudrate=115200&bytesize=7&parity=E&stopbits=2&rtscts=1"
                       "&xonxoff=0&timeout=2.5&idle_timeout=0.2", name="e816")
    url, kwargs = fake_serial[-1]
    assert url == "COM4"
    assert kwargs == {"timeout": 0.0, "baudrate": 115200, "bytesize": 7, "parity": "E", "stopbits": 2,
                      "rtscts": True, "xonxoff": False}
    assert t.timeout == 2.5 and t.idle_timeout == 0.2
    open_transport("serial:///dev/ttyS0?stopbits=1.5&parity=none", name="x")
    assert fake_serial[-1][1]["stopbits"] == 1.5 and fake_serial[-1][1]["parity"] == "N"


@pytest.mark.parametrize("url, key", [
    ("serial:///dev/ttyUSB0?baud=9600", "baud"),                  # a typo is not ignored
    ("serial://COM3?baudrate=9600&flow=rtscts", "flow"),
    ("tcp://127.0.0.1:50000?baudrate=9600", "baudrate"),         # serial keys are serial only
    ("visa://TCPIP0::127.0.0.1::5025::SOCKET?termination=LF", "termination"),
])
def test_unknown_query_keys_are_an_error_naming_the_key(fake_serial, url, key):
    with pytest.raises(TransportConfigError, match=repr(key)):
        open_transport(url, name="x")
    assert fake_serial == []                                      # nothing was opened


@pytest.mark.parametrize("url, key", [
    ("serial://COM3?parity=X", "parity"), ("serial://COM3?stopbits=3", "stopbits"),
    ("serial://COM3?bytesize=9", "bytesize"), ("serial://COM3?rtscts=maybe", "rtscts"),
    ("serial://COM3?baudrate=fast", "baudrate"), ("serial://COM3?timeout=-1", "timeout"),
    ("serial://COM3?idle_timeout=abc", "idle_timeout"), ("serial://COM3?baudrate=1&baudrate=2", "baudrate"),
])
def test_bad_values_name_the_key(fake_serial, url, key):
    with pytest.raises(TransportConfigError, match=key):
        open_transport(url, name="x")
    assert fake_serial == []


def test_config_error_is_a_value_error():
    assert issubclass(TransportConfigError, ValueError)
    with pytest.raises(ValueError):
        open_transport("serial://COM3/extra")


def test_idle_and_overall_timeouts_are_separate_settings():
    srv = OneShotServer(lambda d: b"ok\n")
    t = open_transport(f"tcp://127.0.0.1:{srv.port}?timeout=30&idle_timeout=0.5", name="lkg")
    assert (t.timeout, t.idle_timeout) == (30.0, 0.5)
    t.close()
    srv2 = OneShotServer(lambda d: b"ok\n")
    t2 = TcpTransport("127.0.0.1", srv2.port, timeout=4.0, name="pi", idle_timeout=0.25)
    assert (t2.timeout, t2.idle_timeout) == (4.0, 0.25)
    t2.close()
    srv3 = OneShotServer(lambda d: b"ok\n")
    t3 = open_transport(f"tcp://127.0.0.1:{srv3.port}", name="pi", timeout=3.0)
    assert t3.idle_timeout == 3.0                                 # unset: the overall limit
    t3.close()
    with pytest.raises(TransportConfigError, match="idle_timeout"):
        TcpTransport("127.0.0.1", 1, timeout=1.0, idle_timeout=0.0)


def test_serial_pty_opens_with_parity_and_stopbits():
    master, slave = os.openpty()
    tty.setraw(slave)
    t = open_transport(f"serial://{os.ttyname(slave)}?baudrate=9600&parity=E&stopbits=2&bytesize=7",
                       name="lkg")
    assert t._port.parity == "E" and t._port.stopbits == 2 and t._port.bytesize == 7
    t.write(b"M1\r")
    assert os.read(master, 100) == b"M1\r"
    t.close()
    os.close(master)
    os.close(slave)
