"""Issue 26's two FunctionGenerator defects, pinned by transcripts: an ``ERROR`` (or any unknown)
reply to ``FUNC?`` is a ProtocolError, never a function name; a garbled ``SYST:ERR?`` after a
setting is reported against that setting (whose outcome it leaves unknown)."""
import pytest
from transcript import ScriptedTransport

from capillab.drivers.errors import ProtocolError
from capillab.drivers.function_generator import FunctionGenerator

NOERR = (b"SYST:ERR?\n", b'+0,"No error"\n')


@pytest.mark.parametrize("reply", [b"ERROR\n", b"PULS\n", b"S\xffN\n", b"\n"])
def test_function_query_unknown_reply_is_a_protocol_error(reply):
    t = ScriptedTransport([(b"FUNC?\n", reply)])
    g = FunctionGenerator(t, name="fgen")
    with pytest.raises(ProtocolError) as info:
        g.function()
    assert info.value.command == b"FUNC?\n"
    assert info.value.reply == reply.strip().decode("ascii", "replace").encode()
    assert "fgen" in str(info.value) and "FUNC?" in str(info.value)
    assert t.done()


@pytest.mark.parametrize("reply,name", [(b"SIN\n", "sine"), (b"SQU\n", "square"), (b"RAMP\n", "ramp"),
                                        (b"sin\n", "sine")])
def test_function_query_known_replies(reply, name):
    t = ScriptedTransport([(b"FUNC?\n", reply)])
    assert FunctionGenerator(t).function() == name
    assert t.done()


def test_garbled_error_query_is_reported_against_the_setting():
    t = ScriptedTransport([(b"FUNC SIN\n", b""), (b"SYST:ERR?\n", b"+\xff,\"No e\n")])
    g = FunctionGenerator(t, name="fgen")
    with pytest.raises(ProtocolError) as info:
        g.set_function("sine")
    assert info.value.command == b"FUNC SIN\n"
    assert "FUNC SIN" in str(info.value) and "SYST:ERR?" in str(info.value)
    assert t.done()


def test_garbled_error_query_alone_is_reported_against_itself():
    t = ScriptedTransport([(b"SYST:ERR?\n", b"garbage\n")])
    with pytest.raises(ProtocolError) as info:
        FunctionGenerator(t).error()
    assert info.value.command == b"SYST:ERR?\n"
    assert t.done()


def test_setting_then_clean_error_query_passes():
    t = ScriptedTransport([(b"FUNC SQU\n", b""), NOERR])
    g = FunctionGenerator(t)
    g.set_function("square")
    assert t.done()
