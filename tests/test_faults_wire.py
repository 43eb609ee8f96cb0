"""Every fault class at the wire, on the served C-863 and E-709 (TCP), the LK-G3000 (pty)
and the 33220A (TCP): a raw socket or pty sends the instrument's real query and the fault's
observable effect is checked on the bytes (simulators/faults.py, simulators/server.py).

Queries, from the references summarised in docs/design.md section 2:
- PI GCS 2.0 ``POS? 1`` -> ``1=<float>`` LF (PI MS163E GCS 2.0 command reference, POS?;
  axis ``1`` on the C-863, ``A`` on the E-709);
- Keyence LK-G3000 ``M1`` CR -> ``M1,+01.2345`` CR, out of range ``+FFFFFFF`` (Keyence LK-G3000
  user's manual, communication chapter, measured-value output);
- Agilent 33220A ``FREQ?`` -> ``+1.0000000000000E+03`` LF (Agilent 33220A user's guide,
  SCPI command reference, FREQuency?).
Also the E-816 (GCS 1 over its pty: ``POS? A`` -> a bare value, as the EPICS motor module's
drvPIE816.cc parses it) and the 34461A (``READ?``, Keysight 34460A/34461A operating and
service guide, READ?), since the injection is the same for every served instrument.
"""
import math
import os
import re
import select
import socket
import time

import pytest

from capillab.simulators.bench import SimulatedBench

NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
QUERY = {"pi-c863": (b"POS? 1\n", b"\n", "1="), "pi-e709": (b"POS? A\n", b"\n", "A="),   # prefix: a regex
         "keyence-lkg3000": (b"M1\r", b"\r", "M1,"), "agilent-33220a": (b"FREQ?\n", b"\n", ""),
         "pi-e816": (b"POS? A\n", b"\n", "(A=)?"),
         "keysight-34461a": (b"VOLT:DC:NPLC?\n", b"\n", "")}   # READ? takes 0.4 s at NPLC 10
OOR = {"keyence-lkg3000": {"+FFFFFFF", "-FFFFFFF"}}
TIMEOUT = 0.25
#: how long a link that must stay silent is watched: a served reply comes within milliseconds,
#: and a silent fault never answers, so a short watch cannot make a correct fault fail
SILENT = 0.1


class Link:
    """A raw client: a TCP socket or the slave side of the pty."""

    def __init__(self, bench, name, kind=None):
        self.name = name
        self.bench = bench
        url = bench.config["instruments"][name]["url"]
        self.query, self.term, self.prefix = QUERY[kind or name]
        if url.startswith("serial://"):
            self.fd = os.open(url[len("serial://"):].split("?")[0], os.O_RDWR | os.O_NOCTTY)
            self.sock = None
        else:
            server = next(s for s in bench.servers if s.url == url)
            self.sock = socket.create_connection((server.host, server.port), timeout=TIMEOUT)
            self.fd = None

    def send(self, data=None):
        data = data or self.query
        if self.sock:
            self.sock.sendall(data)
        else:
            os.write(self.fd, data)

    def recv(self, timeout=TIMEOUT):
        """The reply line, None on timeout, "" on a closed link / hang-up."""
        buf, deadline = b"", time.monotonic() + timeout
        while not buf.endswith(self.term):
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                if self.sock:
                    self.sock.settimeout(left)
                    chunk = self.sock.recv(4096)
                else:
                    r, _, _ = select.select([self.fd], [], [], left)
                    if not r:
                        return None
                    chunk = os.read(self.fd, 4096)
            except TimeoutError:
                return None
            except OSError:          # EIO on a pty whose master is gone; ECONNRESET
                return ""
            if not chunk:
                return ""
            buf += chunk
        return buf.decode("latin-1").rstrip("\r\n")

    def ask(self, data=None, timeout=TIMEOUT):
        self.send(data)
        return self.recv(timeout)

    def value(self, reply):
        m = re.match(self.prefix, reply)
        assert m, reply
        return reply[m.end():]

    def close(self):
        if self.sock:
            self.sock.close()
        else:
            os.close(self.fd)


@pytest.fixture
def serve():
    made = []

    def start(name, *specs):
        bench = SimulatedBench.start(name, faults={name: list(specs)} if specs else None)
        link = Link(bench, name)
        made.append((bench, link))
        return bench, link
    yield start
    for bench, link in made:
        link.close()
        bench.stop()


INSTRUMENTS = list(QUERY)


def _good(link, reply):
    v = link.value(reply)
    assert NUMBER.match(v), reply
    assert math.isfinite(float(v))


@pytest.mark.parametrize("name", INSTRUMENTS)
def test_no_fault_replies_a_finite_number(serve, name):
    bench, link = serve(name)
    for _ in range(3):
        _good(link, link.ask())
    assert not bench.faults


@pytest.mark.parametrize("name", INSTRUMENTS)
def test_drop_loses_one_reply(serve, name):
    bench, link = serve(name, "drop")
    assert link.ask(timeout=SILENT) is None
    _good(link, link.ask())
    inj = bench.faults[name]
    assert inj.has_fired("drop") and [e.kind for e in inj.fired] == ["drop"]


@pytest.mark.parametrize("name", INSTRUMENTS)
def test_garble_makes_the_number_unparseable(serve, name):
    bench, link = serve(name, "garble")
    reply = link.ask()
    v = link.value(reply)
    assert "#" in v
    with pytest.raises(ValueError):
        float(v)
    _good(link, link.ask())
    assert bench.faults[name].fired[0].kind == "garble"


@pytest.mark.parametrize("name", INSTRUMENTS)
def test_delay_past_the_timeout_then_the_late_reply_arrives(serve, name):
    bench, link = serve(name, "delay@by=300ms")
    t0 = time.monotonic()
    assert link.ask(timeout=SILENT) is None           # the client's read times out
    late = link.recv(timeout=1.0)
    assert late is not None and time.monotonic() - t0 >= 0.28
    _good(link, late)
    assert bench.faults[name].fired_at("delay") >= t0


@pytest.mark.parametrize("name", INSTRUMENTS)
def test_close_ends_the_link(serve, name):
    bench, link = serve(name, "close")
    assert link.ask() == ""
    assert bench.faults[name].closed
    if link.sock:                                      # TCP: once, so a new connection works
        again = Link(bench, name)
        try:
            _good(again, again.ask())
        finally:
            again.close()


@pytest.mark.parametrize("name", INSTRUMENTS)
def test_stall_keeps_the_link_open_and_silent(serve, name):
    bench, link = serve(name, "stall")
    assert link.ask(timeout=SILENT) is None
    assert link.ask(timeout=SILENT) is None            # not closed: a timeout, not EOF
    assert bench.faults[name].stalled
    if link.sock:
        again = Link(bench, name)
        try:
            assert again.ask(timeout=SILENT) is None
        finally:
            again.close()


@pytest.mark.parametrize("name", INSTRUMENTS)
@pytest.mark.parametrize("repeat", [False, True])
def test_nan_once_or_repeated(serve, name, repeat):
    bench, link = serve(name, "nan@repeat" if repeat else "nan")
    assert link.value(link.ask()) == "nan"
    second = link.ask()
    if repeat:
        assert link.value(second) == "nan"
        assert len(bench.faults[name].fired) == 2
    else:
        _good(link, second)
        assert len(bench.faults[name].fired) == 1


@pytest.mark.parametrize("name", INSTRUMENTS)
def test_out_of_range_uses_the_instruments_token_or_a_huge_value(serve, name):
    bench, link = serve(name, "out-of-range")
    v = link.value(link.ask())
    if name in OOR:
        assert v in OOR[name]
    else:
        assert abs(float(v)) >= 1e37
    _good(link, link.ask())


@pytest.mark.parametrize("name", INSTRUMENTS)
def test_slow_is_late_but_within_the_timeout(serve, name):
    bench, link = serve(name, "slow@repeat")
    for _ in range(2):
        t0 = time.monotonic()
        reply = link.ask(timeout=0.5)
        dt = time.monotonic() - t0
        _good(link, reply)
        assert 0.045 <= dt < 0.4, dt
    assert [e.kind for e in bench.faults[name].fired] == ["slow", "slow"]
