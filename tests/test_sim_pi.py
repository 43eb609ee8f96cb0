"""The simulated C-863 and E-709 as a GCS client that is not capillab's driver sees them:
raw sockets, bytes from the GCS 2.0 reference."""
import socket
import subprocess
import sys
import time

import pytest

from capillab.simulators.bench import SimulatedBench


class RawGCS:
    def __init__(self, host, port):
        self.s = socket.create_connection((host, port), timeout=2)
        self.buf = b""

    def send(self, text):
        self.s.sendall(text.encode() + b"\n")

    def line(self, timeout=1.0):
        self.s.settimeout(timeout)
        while b"\n" not in self.buf:
            self.buf += self.s.recv(4096)
        line, self.buf = self.buf.split(b"\n", 1)
        return line

    def ask(self, text):
        self.send(text)
        lines = []
        while True:
            ln = self.line()
            if ln.endswith(b" "):
                lines.append(ln[:-1].decode("latin-1"))
            else:
                lines.append(ln.decode("latin-1"))
                return lines

    def err(self):
        return int(self.ask("ERR?")[0])

    def silent(self, wait=0.15):
        self.s.settimeout(wait)
        try:
            data = self.s.recv(100)
        except TimeoutError:
            return True
        return data == b""


@pytest.fixture
def c863():
    bench = SimulatedBench.start("pi-c863")
    url = bench.config["instruments"]["pi-c863"]["url"]
    host, port = url[len("tcp://"):].rsplit(":", 1)
    client = RawGCS(host, int(port))
    yield client, bench.world
    bench.stop()


def test_connect_queries(c863):
    c, _ = c863
    assert "C-863" in c.ask("*IDN?")[0]
    assert c.ask("CSV?") == ["2.0"]
    assert c.ask("SAI?") == ["1"]
    help_lines = c.ask("HLP?")
    assert help_lines[0].startswith("The following") and "MOV" in help_lines and len(help_lines) > 10
    assert len(c.ask("HPA?")) >= 3


def test_unknown_command_gets_no_reply_and_error_2(c863):
    c, _ = c863
    c.send("FOO 1")
    assert c.silent()
    assert c.err() == 2
    assert c.err() == 0   # reading clears


def test_move_before_reference_is_error_5_then_reference_takes_time(c863):
    c, _ = c863
    c.send("MOV 1 5")
    assert c.err() == 5
    c.send("FRF 1")
    assert c.err() == 0
    assert c.ask("FRF? 1") == ["1=0"]
    t0 = time.monotonic()
    while c.ask("FRF? 1") != ["1=1"]:
        assert time.monotonic() - t0 < 5
        time.sleep(0.02)
    assert time.monotonic() - t0 > 0.1


def _wait_on_target(c, axis, limit=3.0):
    t0 = time.monotonic()
    while c.ask(f"ONT? {axis}") != [f"{axis}=1"]:
        assert time.monotonic() - t0 < limit, "never on target"
        time.sleep(0.01)


def _reference(c):
    c.send("FRF 1")
    while c.ask("FRF? 1") != ["1=1"]:
        time.sleep(0.01)


def test_limits_error_7_and_moves_take_time(c863):
    c, _ = c863
    _reference(c)
    lo = float(c.ask("TMN? 1")[0].split("=")[1])
    hi = float(c.ask("TMX? 1")[0].split("=")[1])
    assert (lo, hi) == (0.0, 25.0)
    c.send("MOV 1 30")
    assert c.err() == 7
    start = float(c.ask("POS? 1")[0].split("=")[1])
    c.send("VEL 1 1.0")
    c.send(f"MOV 1 {start + 0.3}")                       # 0.3 s at 1 mm/s
    assert c.err() == 0
    assert c.ask("ONT? 1") == ["1=0"]
    c.s.sendall(b"\x07")
    assert c.line() == b"\xb0"
    c.s.sendall(b"\x05")
    assert c.line() == b"1"
    time.sleep(0.1)
    mid = float(c.ask("POS? 1")[0].split("=")[1])
    assert start < mid < start + 0.3
    _wait_on_target(c, "1")
    assert float(c.ask("POS? 1")[0].split("=")[1]) == pytest.approx(start + 0.3)
    assert float(c.ask("MOV? 1")[0].split("=")[1]) == pytest.approx(start + 0.3)


def test_stop_sets_error_10_and_stops_motion(c863):
    c, _ = c863
    _reference(c)
    start = float(c.ask("POS? 1")[0].split("=")[1])
    c.send(f"MOV 1 {start + 2}")
    time.sleep(0.05)
    c.send("STP")
    assert c.err() == 10
    p1 = float(c.ask("POS? 1")[0].split("=")[1])
    time.sleep(0.05)
    assert float(c.ask("POS? 1")[0].split("=")[1]) == p1 < start + 2
    assert c.ask("ONT? 1") == ["1=1"]
    c.s.sendall(b"\x18")
    assert c.err() == 10


def test_parameter_errors(c863):
    c, _ = c863
    c.send("MOV 2 1")
    assert c.err() == 15
    c.send("MOV 1")
    assert c.err() == 24
    c.send("MOV 1 abc")
    assert c.err() == 1
    c.send("SVO 1 3")
    assert c.err() == 17


def test_servo_off_blocks_moves(c863):
    c, _ = c863
    _reference(c)
    c.send("SVO 1 0")
    assert c.ask("SVO? 1") == ["1=0"]
    c.send("MOV 1 5")
    assert c.err() == 5


def test_daisy_chain(c863):
    c, _ = c863
    assert c.ask("1 POS? 1")[0].startswith("0 1 1=")
    c.send("3 POS? 1")
    assert c.silent()


def test_e709_axis_names_and_micrometres():
    bench = SimulatedBench.start("pi-e709")
    host, port = bench.config["instruments"]["pi-e709"]["url"][6:].rsplit(":", 1)
    c = RawGCS(host, int(port))
    try:
        assert c.ask("SAI?") == ["A"]
        assert c.ask("TMX? A") == ["A=200.0000000"]
        c.send("VEL A 1000")                              # um/s: the 150 um take 0.15 s
        c.send("MOV A 150")
        assert c.err() == 0
        assert c.ask("VEL? A") == ["A=1000.0000000"]
        _wait_on_target(c, "A")
        assert float(c.ask("POS? A")[0].split("=")[1]) == pytest.approx(150.0)
    finally:
        bench.stop()


def test_sim_serve_alone_from_the_cli():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    proc = subprocess.Popen([sys.executable, "-m", "capillab.daq.cli", "sim", "serve", "pi-c863",
                             "--listen", f"tcp://127.0.0.1:{port}"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert first.strip() == "[bench]"
        deadline = time.monotonic() + 30
        while True:
            try:
                c = RawGCS("127.0.0.1", port)
                break
            except OSError:
                assert time.monotonic() < deadline
                time.sleep(0.1)
        assert "C-863" in c.ask("*IDN?")[0]
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0


def test_daisy_chain_single_character_commands_and_sender(c863):
    """MS249E 8.3: '<target> <char>' for single-character commands; the reply starts
    '<sender or 0> <addr> '."""
    c, _ = c863
    assert c.ask("1 \x05") == ["0 1 0"]
    assert c.ask("1 \x07") == ["0 1 \xb1"]
    assert c.ask("1 0 *IDN?")[0].startswith("0 1 (c)")
    c.send("1 \x18")
    assert c.ask("1 ERR?") == ["0 1 10"]
    c.send("4 \x05")
    assert c.silent()


def test_soft_limits_nlm_plm(c863):
    """PIPython gcsbasecommands NLM/PLM/NLM?/PLM?; error 7 beyond them, error 27 ('Soft
    limit out of range', PIPython gcserror) outside the travel range or crossed."""
    c, _ = c863
    _reference(c)
    assert c.ask("NLM? 1") == ["1=0.0000000"] and c.ask("PLM? 1") == ["1=25.0000000"]
    c.send("NLM 1 4")
    c.send("PLM 1 6")
    assert c.err() == 0
    assert c.ask("PLM? 1") == ["1=6.0000000"]
    c.send("MOV 1 7")
    assert c.err() == 7
    c.send("MOV 1 5")
    assert c.err() == 0
    c.send("NLM 1 7")
    assert c.err() == 27
    c.send("PLM 1 26")
    assert c.err() == 27
    c.send("NLM 1 0")
    c.send("PLM 1 25")
    assert c.err() == 0


def test_servo_update_time_parameter(c863):
    """PIPython pitools getservotime: SPA? 1 0x0E000200 (C-863.11: 50 us in its SERVOTIMES);
    an unknown parameter gives no reply and error 54."""
    c, _ = c863
    key, value = c.ask("SPA? 1 0x0E000200")[0].split("=")
    assert key.split() == ["1", "0xE000200"] and float(value) == pytest.approx(50e-6)
    c.send("SPA? 1 0x12345")
    assert c.silent()
    assert c.err() == 54


def test_stop_ends_the_wave_generator():
    """PIPython gcsbasecommands STP: stops 'wave generator output (e.g. WGO)' too."""
    bench = SimulatedBench.start("pi-e709")
    host, port = bench.config["instruments"]["pi-e709"]["url"][6:].rsplit(":", 1)
    c = RawGCS(host, int(port))
    try:
        c.send("WAV 1 X SIN_P 1000 10 95 1000 0 500")
        c.send("WSL 1 1")
        c.send("WGO 1 1")
        assert c.err() == 0 and c.ask("WGO? 1") == ["1=1"]
        assert bench.instrument.last_wave_step == pytest.approx(95e-6, rel=1e-3)   # from 0 um
        c.send("STP")
        assert c.err() == 10 and c.ask("WGO? 1") == ["1=0"]
        p1 = c.ask("POS? A")
        time.sleep(0.05)
        assert c.ask("POS? A") == p1
    finally:
        bench.stop()
