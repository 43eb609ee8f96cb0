"""The transport read path for long replies (issue 12 item 5): an idle timeout that restarts
whenever bytes arrive, as PIPython's reader does, and a separate overall limit; progress as
bytes arrive. Over real TCP sockets and a pty, with a peer that trickles, stalls or babbles."""
import os
import socket
import threading
import time
import tty

import pytest

from capillab.drivers.errors import InstrumentTimeout
from capillab.drivers.transport import SerialTransport, TcpTransport


class Peer:
    """A TCP peer that sends ``chunks`` with ``gap`` seconds between them once connected."""

    def __init__(self, chunks, gap):
        self.srv = socket.socket()
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(1)
        self.port = self.srv.getsockname()[1]
        self.chunks, self.gap = chunks, gap
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        conn, _ = self.srv.accept()
        with conn:
            for c in self.chunks:
                if self.stop.wait(self.gap):
                    return
                try:
                    conn.sendall(c)
                except OSError:
                    return
            self.stop.wait(5)

    def close(self):
        self.stop.set()
        self.thread.join(2)
        self.srv.close()


@pytest.fixture
def peer():
    made = []

    def make(chunks, gap, timeout):
        p = Peer(chunks, gap)
        made.append(p)
        t = TcpTransport("127.0.0.1", p.port, timeout=timeout, name="lkg")
        t.last_command = b"AO,1\r"
        made.append(t)
        return t

    yield make
    for m in made:
        m.close()


def test_a_long_reply_that_keeps_flowing_outlives_the_idle_timeout(peer):
    """Idle timeout restarts on every byte: 7 pieces 50 ms apart take 0.35 s, beyond the 0.2 s
    idle timeout, and arrive whole."""
    chunks = [b"AO" + b",+0001.00" * 50] * 6 + [b",+0002.00\r"]
    t = peer(chunks, 0.05, timeout=0.2)
    seen = []
    t0 = time.monotonic()
    out = t.read_until(b"\r", overall=5.0, on_data=seen.append)
    assert time.monotonic() - t0 > 0.25
    assert out == b"".join(chunks)
    assert b"".join(seen) == out and len(seen) >= 4


def test_a_stalled_reply_times_out_after_the_idle_time_with_the_partial_kept(peer):
    """A reply that stops mid-way (link stalled) is an InstrumentTimeout after ``idle``, not
    after the overall limit; the partial bytes are in the error."""
    t = peer([b"AO,+0001.00", b",+0002.00"], 0.02, timeout=0.15)
    t0 = time.monotonic()
    with pytest.raises(InstrumentTimeout, match="idle") as exc:
        t.read_until(b"\r", overall=30.0)
    assert 0.1 < time.monotonic() - t0 < 1.0
    assert exc.value.reply == b"AO,+0001.00,+0002.00"
    assert "AO,1" in str(exc.value)


def test_a_babbling_link_hits_the_overall_limit(peer):
    """Bytes that keep coming without the terminator stop at the overall limit."""
    t = peer([b"+0001.00,"] * 400, 0.01, timeout=0.2)
    t0 = time.monotonic()
    with pytest.raises(InstrumentTimeout, match="overall"):
        t.read_until(b"\r", overall=0.25)
    assert 0.22 < time.monotonic() - t0 < 1.0


def test_without_an_overall_limit_the_transport_timeout_caps_a_reply(peer):
    """No overall limit given: the transport's ``timeout`` caps one reply, so an ordinary read
    can never hang on a babbling link that keeps beating the idle timeout."""
    t = peer([b"x"] * 400, 0.01, timeout=0.25)
    t.idle_timeout = 0.05
    t0 = time.monotonic()
    with pytest.raises(InstrumentTimeout, match="overall"):
        t.read_until(b"\r")
    assert 0.22 < time.monotonic() - t0 < 1.0


def test_the_idle_timeout_alone_restarts_with_every_chunk(peer):
    """``idle_timeout`` (a URL setting) is the silence allowed; bytes keep arriving every
    10 ms, so only the overall limit ends this read."""
    t = peer([b"x"] * 400, 0.01, timeout=0.25)
    t.idle_timeout = 0.05
    t0 = time.monotonic()
    with pytest.raises(InstrumentTimeout, match="overall"):
        t.read_until(b"\r")
    assert 0.2 < time.monotonic() - t0 < 0.6


def test_two_replies_in_one_chunk_and_a_split_terminator(peer):
    """The buffer keeps what follows the terminator; a two-byte terminator split across chunks
    is still found (the search resumes one byte back)."""
    t = peer([b"R0\rQ0\r", b"A\r", b"\nB\r\n"], 0.02, timeout=0.5)
    assert t.read_until(b"\r") == b"R0\r"
    assert t.read_until(b"\r") == b"Q0\r"
    assert t.read_until(b"\r\n") == b"A\r\n"
    assert t.read_until(b"\r\n") == b"B\r\n"


def test_over_a_pty_the_same():
    """The serial transport (pyserial on a pty, as the simulated LK-G) reads a reply that is
    slower in all than the idle timeout."""
    master, slave = os.openpty()
    tty.setraw(slave)
    t = SerialTransport(os.ttyname(slave), timeout=0.2, name="lkg", baudrate=115200)

    def trickle():
        for _ in range(5):                    # 0.25 s in all, the idle timeout 0.2 s
            time.sleep(0.05)
            os.write(master, b",+0001.00" * 20)
        os.write(master, b"\r")

    th = threading.Thread(target=trickle, daemon=True)
    th.start()
    try:
        out = t.read_until(b"\r", overall=5.0)
        assert len(out) == 5 * 20 * 9 + 1
    finally:
        th.join(2)
        t.close()
        os.close(master)
        os.close(slave)
