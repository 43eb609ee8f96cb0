"""The SCPI simulators' parser and common commands, byte for byte (SCPI-99 vol. 1 ch. 6-7,
IEEE 488.2 ch. 10-11): written from the standards, independently of any client."""
import pytest

from capillab.simulators.scpi_sim import Agilent33220ASim, Dmm34461ASim, match


def q(sim, text):
    return sim.feed(text.encode() + b"\n").decode()


def errors(sim):
    out = []
    while True:
        e = q(sim, "SYST:ERR?").strip()
        if e.startswith("+0"):
            return out
        out.append(int(e.split(",")[0]))


@pytest.mark.parametrize("header,pattern,ok", [
    ("VOLT:OFFS", "[SOURce#:]VOLTage:OFFSet", True),
    ("source:voltage:offset", "[SOURce#:]VOLTage:OFFSet", True),
    ("SOUR1:VOLT:OFFS", "[SOURce#:]VOLTage:OFFSet", True),
    (":VOLT:OFFS", "[SOURce#:]VOLTage:OFFSet", True),
    ("VOLTA:OFFS", "[SOURce#:]VOLTage:OFFSet", False),        # neither short nor long form
    ("VOLT:OFFS?", "[SOURce#:]VOLTage:OFFSet", False),        # a query is not the command
    ("SENS:VOLT:DC:NPLC", "[SENSe:]VOLTage[:DC]:NPLCycles", True),
    ("VOLT:NPLCYCLES", "[SENSe:]VOLTage[:DC]:NPLCycles", True),
    ("VOLT1:NPLC", "[SENSe:]VOLTage[:DC]:NPLCycles", False),  # no suffix on this node
])
def test_header_matching(header, pattern, ok):
    assert match(header, pattern) is ok


def test_common_commands_are_all_served():
    g = Agilent33220ASim()
    assert q(g, "*idn?").startswith("Agilent Technologies,33220A")
    assert q(g, "*OPT?") == "0\n" and q(g, "*TST?") == "+0\n" and q(g, "*OPC?") == "1\n"
    for cmd in ("*RST", "*CLS", "*WAI", "*OPC", "*ESE 60", "*SRE 32"):
        assert q(g, cmd) == ""
    assert q(g, "*ESE?") == "+60\n" and q(g, "*SRE?") == "+32\n"
    assert q(g, "*ESR?") == "+1\n" and q(g, "*ESR?") == "+0\n"          # *OPC set bit 0; read clears
    assert q(g, "SYST:VERS?").strip() == g.SCPI_VERSION
    assert errors(g) == []


def test_error_classes_set_the_event_status_register_and_the_status_byte():
    g = Agilent33220ASim()
    q(g, "*ESE 255")
    q(g, "NO:SUCH:THING")            # -113: command error, bit 5
    q(g, "FREQ 1E9")                 # -222: execution error, bit 4
    assert q(g, "*STB?") == f"+{0x04 | 0x20}\n"                        # error queue + ESB
    assert q(g, "*ESR?") == f"+{0x20 | 0x10}\n"
    assert errors(g) == [-113, -222]
    q(g, "BOGUS")
    q(g, "*CLS")
    assert q(g, "*ESR?") == "+0\n" and errors(g) == []


def test_error_queue_overflow_keeps_twenty_with_the_last_replaced():
    d = Dmm34461ASim(time_scale=0.0)
    for _ in range(25):
        q(d, "BOGUS")
    got = [q(d, "SYST:ERR?").strip() for _ in range(21)]
    assert got[:19] == ['-113,"Undefined header"'] * 19
    assert got[19] == '-350,"Queue overflow"' and got[20] == '+0,"No error"'


def test_compound_messages_follow_the_path_rule_and_join_replies():
    d = Dmm34461ASim(time_scale=0.0)
    assert q(d, "VOLT:DC:RANG 1;NPLC 1;:SAMP:COUN 2;*OPC?;:VOLT:DC:NPLC?;RANG?") == \
        "1;+1.00000000E+00;+1.00000000E+00\n"
    assert d.nplc == 1.0 and d.range_value == 1.0 and d.count == 2
    q(d, "FUNC \"VOLT\";NPLC 10")             # FUNC is at the root: NPLC is not a root command
    assert errors(d) == [-113] and d.nplc == 1.0


def test_min_max_def_and_unit_suffixes():
    g = Agilent33220ASim()
    q(g, "FREQ MAX")
    assert float(q(g, "FREQ?")) == 20e6
    q(g, "FREQ 2.5 KHZ")
    assert float(q(g, "FREQ?")) == 2500.0
    q(g, "FREQ DEF")
    assert float(q(g, "FREQ?")) == 1000.0
    assert float(q(g, "FREQ? MIN")) == 1e-6
    q(g, "VOLT 200 MV")
    assert float(q(g, "VOLT?")) == pytest.approx(0.2)
    q(g, "FREQ 3 FURLONGS")
    assert errors(g) == [-131]


def test_numeric_suffix_one_is_the_only_channel():
    g = Agilent33220ASim()
    q(g, "OUTPut1 ON")
    assert q(g, "OUTP1?") == "1\n" and q(g, "SOURce1:FUNCtion?") == "SIN\n"
    q(g, "OUTP2 OFF")
    assert errors(g) == [-114] and g.output


def test_dmm_function_range_resolution_and_line_frequency():
    d = Dmm34461ASim(time_scale=0.0, line_frequency=60.0)
    assert q(d, "FUNC?") == '"VOLT"\n' and q(d, "SYST:LFR?") == "+60\n"
    q(d, "FUNC \"CURR\"")
    assert errors(d) == [-224]                                   # only DC volts are simulated
    q(d, "VOLT:RANG 5")                                          # the next range up: 10 V
    assert float(q(d, "VOLT:DC:RANG?")) == 10.0 and q(d, "VOLT:RANG:AUTO?") == "0\n"
    q(d, "VOLT:DC:RES 3E-5")                                     # 10 V x 3 ppm: NPLC 1
    assert float(q(d, "VOLT:NPLC?")) == 1.0
    assert float(q(d, "VOLT:DC:RES?")) == pytest.approx(3e-5)
    q(d, "VOLT:DC:RANG:AUTO ON")
    assert q(d, "VOLT:RANG:AUTO?") == "1\n" and q(d, "TRIG:SOUR?") == "IMM\n"
    assert errors(d) == []


def test_bus_trigger_on_the_dmm():
    d = Dmm34461ASim(time_scale=0.0, source=lambda: 0.5)
    q(d, "*TRG")
    assert errors(d) == [-211]                                   # not waiting for a bus trigger
    q(d, "TRIG:SOUR BUS;:INIT")
    assert d.waiting
    q(d, "*TRG")
    assert float(q(d, "FETC?")) == pytest.approx(0.5, abs=1e-3) and errors(d) == []


def test_33220a_burst_and_bus_trigger():
    g = Agilent33220ASim()
    q(g, "*TRG")
    assert errors(g) == [-211]
    q(g, "BURS:STAT ON;MODE TRIG;NCYC 10")
    q(g, "TRIG:SOUR BUS")
    q(g, "*TRG;*WAI")
    assert g.bursts == 1 and q(g, "BURS:NCYC?").strip() == "+1.0000000000000E+01"
    q(g, "BURS:NCYC INF;:TRIG:SOUR IMM")                       # infinite bursts need a trigger
    assert errors(g) == [-221]
    q(g, "FUNC NOIS")                                           # no burst of noise
    assert errors(g) == [-221]


def test_33220a_high_low_levels_and_limits():
    g = Agilent33220ASim()
    q(g, "VOLT:HIGH 1;LOW -0.5")
    assert float(q(g, "VOLT?")) == pytest.approx(1.5) and float(q(g, "VOLT:OFFS?")) == pytest.approx(0.25)
    q(g, "VOLT:LOW 0.999")                                      # less than 10 mV apart
    assert errors(g) == [-222]
    q(g, "VOLT:HIGH 6")                                         # beyond 5 V into 50 ohm
    assert errors(g) == [-222]
