"""Keysight/Agilent 33220A and 33500-series function generators, SCPI over VISA or TCP
(LF-terminated), built on the SCPI base (drivers/scpi.py): each setting is a Control with its
query, set command, parse, unit and a validator holding this model's limits. Every setting is
followed by ``SYST:ERR?``; a non-zero code raises CommandRejected with the instrument's own
message.

``sine()`` / ``apply()`` set function, frequency, amplitude and offset together with one
``APPLy:<function> <f>,<Vpp>,<offset>`` (33220A User's Guide, chapter 4 "Using the APPLy
Command"), after an explicit ``OUTP:LOAD`` (INF unless told otherwise: an amplifier input is
high impedance; the APPLy limits depend on the termination, which APPLy does not change) and
``VOLT:UNIT VPP``. No stale replies (issue 24): before every query the link must be quiet
(Transport.check_quiet: a duplicated or late reply is a StaleReply, never the next answer),
and a ``SYST:ERR?`` reply must have its own shape, ``<code>,"<message>"`` (SCPI-99 vol. 2,
21.8.8; 33220A User's Guide p. 230), which the reply to any other query of this driver
does not. The stop (``OUTP OFF``) is confirmed by reading ``OUTP?`` back as ``0`` after the
error queue said 0: a one-behind ``SYST:ERR?`` reply cannot satisfy both. Separate
``FUNC``/``FREQ``/``VOLT``/``VOLT:OFFS`` commands can pass through a
state the generator must correct, with a -221 "Settings conflict" (User's Guide p. 184,
VOLTage:OFFSet "Limits Due to Amplitude"). ``MODEL_LIMITS`` is checked before anything is sent.

ASSUMPTIONS

| what | value | source |
|---|---|---|
| 33220A sine/square max | 20 MHz | 33220A data sheet / User's Guide (pymeasure agilent33220A.py: 1 uHz..20 MHz) |
| 33220A ramp max | 200 kHz | 33220A User's Guide (ramp limit) |
| 33220A amplitude into 50 ohm | 10 mVpp .. 10 Vpp; 5 V peak (|offset| + Vpp/2) | User's Guide p. 184 (Vmax 5 V into 50 ohm, 10 V high-Z) |
| 33500 sine/square max | 20 MHz (the 33509B..33512B figure; 30 MHz models are not assumed) | 33500B data sheet; set ``model="33500-30MHz"`` for a 30 MHz unit |
| 33500 amplitude into 50 ohm | 1 mVpp .. 10 Vpp | 33500 data sheet |
| other loads | amplitude limits scale with 2R/(R+50) (50 ohm source) | User's Guide, OUTPut:LOAD |
"""  # noqa: E501
from __future__ import annotations

from .errors import LimitError, ProtocolError
from .scpi import ERROR_REPLY, Control, ScpiInstrument, flag, number, on_off
from .transport import Transport

__all__ = ["ERROR_REPLY", "FUNCTIONS", "MODEL_LIMITS", "FunctionGenerator"]

FUNCTIONS = {"sine": "SIN", "square": "SQU", "ramp": "RAMP"}
#: the generators' own limits (data sheets; see ASSUMPTIONS), checked before sending. Amplitudes
#: are Vpp into 50 ohm; ``vpeak`` is the largest |offset| + Vpp/2 into 50 ohm.
MODEL_LIMITS = {
    "33220A": {"sine": 20e6, "square": 20e6, "ramp": 200e3, "f_min": 1e-6,
               "vpp_min": 10e-3, "vpp_max": 10.0, "vpeak": 5.0},
    "33500": {"sine": 20e6, "square": 20e6, "ramp": 200e3, "f_min": 1e-6,
              "vpp_min": 1e-3, "vpp_max": 10.0, "vpeak": 5.0},
    "33500-30MHZ": {"sine": 30e6, "square": 30e6, "ramp": 200e3, "f_min": 1e-6,
                    "vpp_min": 1e-3, "vpp_max": 10.0, "vpeak": 5.0},
}


def _function_reply(gen: FunctionGenerator, command: str, reply: str) -> str:
    """``FUNC?`` as one of FUNCTIONS' names; any other reply (``ERROR``, a function this
    driver does not drive, garbled bytes) is a ProtocolError naming it."""
    names = {v: k for k, v in FUNCTIONS.items()}
    if reply.upper() not in names:
        raise ProtocolError(gen.name, f"FUNC? reply is not one of {', '.join(names)}", b"FUNC?\n",
                            reply.encode())
    return names[reply.upper()]


def _load_reply(gen: FunctionGenerator, command: str, reply: str) -> float | None:
    """``OUTP:LOAD?`` in ohm; the 9.9E+37 the generator reads for INF is None (high impedance)."""
    value = number(gen, command, reply)
    return None if value > 1e30 else value


def _check_load(gen: FunctionGenerator, ohms: float | None) -> None:
    """33220A User's Guide, OUTPut:LOAD: 1 ohm .. 10 kohm, or INF."""
    if ohms is not None and not 1.0 <= ohms <= 10e3:
        raise LimitError(gen.name, f"load {ohms:g} ohm is outside 1 ohm..10 kohm (or None for INF)")


class FunctionGenerator(ScpiInstrument):
    #: the settings, each checked against MODEL_LIMITS (for this model and load) before sending
    waveform = Control("FUNC?", "FUNC {}", "output function, one of FUNCTIONS", parse=_function_reply,
                       encode=FUNCTIONS.__getitem__, validator=lambda g, f: g.check(f))
    frequency_hz = Control("FREQ?", "FREQ {:.10g}", "output frequency", unit="Hz",
                           validator=lambda g, hz: g.check(g._function, frequency=hz))
    amplitude_vpp = Control("VOLT?", ("VOLT:UNIT VPP", "VOLT {:.10g}"), "amplitude, peak to peak (the "
                            "unit is set to VPP first)", unit="V", validator=lambda g, v: g.check(vpp=v))
    offset_v = Control("VOLT:OFFS?", "VOLT:OFFS {:.10g}", "DC offset", unit="V",
                       validator=lambda g, v: g.check(offset=v))
    output_enabled = Control("OUTP?", "OUTP {}", "output relay on", parse=flag, encode=on_off)
    load_ohm = Control("OUTP:LOAD?", "OUTP:LOAD {}", "the load the amplitude refers to; None is high "
                       "impedance (INF)", unit="ohm", parse=_load_reply, validator=_check_load,
                       encode=lambda r: "INF" if r is None else f"{r:.6g}")

    def __init__(self, transport: Transport, name: str = "fgen", model: str = "33220A",
                 load: float | None = None):
        key = model.upper()
        if key not in MODEL_LIMITS:
            raise ValueError(f"{name}: model {model!r} is not one of {', '.join(MODEL_LIMITS)}")
        super().__init__(transport, name)
        self.model = model
        self.limits = MODEL_LIMITS[key]
        self.load_ohms = load            # None: high impedance (OUTP:LOAD INF)
        self._function: str | None = None

    # -- limits -------------------------------------------------------------------------------
    def _scale(self) -> float:
        """Amplitude limits relative to 50 ohm: 2R/(R+50) (2 for high impedance)."""
        r = self.load_ohms
        return 2.0 if r is None else 2.0 * r / (r + 50.0)

    def check(self, function: str | None = None, frequency: float | None = None,
              vpp: float | None = None, offset: float | None = None) -> None:
        """Raise LimitError if the settings leave MODEL_LIMITS (nothing is sent)."""
        lim, s = self.limits, self._scale()
        if function is not None and function not in FUNCTIONS:
            raise ValueError(f"{self.name}: function must be one of {', '.join(FUNCTIONS)}")
        if frequency is not None:
            f_max = lim[function] if function else max(lim[f] for f in FUNCTIONS)
            if not (lim["f_min"] <= frequency <= f_max):
                raise LimitError(self.name, f"{frequency:g} Hz is outside the {self.model}'s "
                                 f"{lim['f_min']:g} Hz..{f_max:g} Hz for {function or 'any function'}")
        if vpp is not None and not (lim["vpp_min"] * s - 1e-12 <= vpp <= lim["vpp_max"] * s + 1e-12):
            raise LimitError(self.name, f"{vpp:g} Vpp is outside the {self.model}'s {lim['vpp_min'] * s:g}.."
                             f"{lim['vpp_max'] * s:g} Vpp into {self._load_text()}")
        if offset is not None:
            half = (vpp or 0.0) / 2
            if abs(offset) + half > lim["vpeak"] * s + 1e-12:
                raise LimitError(self.name, f"offset {offset:g} V with {2 * half:g} Vpp exceeds the "
                                 f"{self.model}'s {lim['vpeak'] * s:g} V peak into {self._load_text()}")

    def _load_text(self) -> str:
        return "high impedance" if self.load_ohms is None else f"{self.load_ohms:g} ohm"

    # -- identity -----------------------------------------------------------------------------
    def identity(self) -> dict:
        return {"instrument": self.name, "idn": self.idn(), "model": self.model,
                "load": self._load_text(), "limits": dict(self.limits)}

    # -- single settings, through the Controls ---------------------------------------------------
    def set_function(self, function: str) -> None:
        self.waveform = function
        self._function = function

    def function(self) -> str:
        return self.waveform

    def set_frequency(self, hz: float) -> None:
        self.frequency_hz = hz

    def frequency(self) -> float:
        return self.frequency_hz

    def set_amplitude(self, vpp: float) -> None:
        """Amplitude in volts peak to peak (``VOLT:UNIT VPP`` first)."""
        self.amplitude_vpp = vpp

    def amplitude(self) -> float:
        return self.amplitude_vpp

    def set_offset(self, volts: float) -> None:
        self.offset_v = volts

    def offset(self) -> float:
        return self.offset_v

    def output(self, on: bool) -> None:
        self.output_enabled = on

    def output_on(self) -> bool:
        return self.output_enabled

    def set_load(self, ohms: float | None) -> None:
        """``OUTP:LOAD``: the load the amplitude refers to; None for high impedance (INF)."""
        self.load_ohm = ohms
        self.load_ohms = ohms

    def load(self) -> float | None:
        return self.load_ohm

    # -- everything at once -------------------------------------------------------------------
    def apply(self, function: str, frequency: float, vpp: float, offset: float = 0.0) -> None:
        """Load, unit, then ``APPL:<func> f,vpp,offset``: no intermediate state to conflict.
        The output state is left as it is."""
        self.check(function, frequency, vpp, offset)
        self.set_load(self.load_ohms)
        self.send("VOLT:UNIT VPP")
        self.send(f"APPL:{FUNCTIONS[function]} {frequency:.10g},{vpp:.10g},{offset:.10g}")
        self._function = function

    def sine(self, frequency: float, vpp: float, offset: float = 0.0) -> None:
        """Set up a sine and switch the output on (WaveformSource)."""
        self.apply("sine", frequency, vpp, offset)
        self.output(True)

    def stop(self) -> None:
        """The safe state: output off, confirmed. Whatever was left on the link is discarded
        first (a stop goes out after any fault); ``OUTP OFF``, the error queue must read 0, and
        ``OUTP?`` must read back ``0``, else InstrumentError."""
        self.t.flush()
        self.output(False)
        state = self.query("OUTP?")
        if state not in ("0", "OFF"):
            raise ProtocolError(self.name, f"stop not confirmed: OUTP? reads {state!r} after OUTP OFF",
                                b"OUTP?\n", state.encode())


# --- registry -----------------------------------------------------------------------------------

def _spec(model: str):
    from .interfaces import Stoppable, Waveform, WaveformState
    from .registry import STOP_GENERATOR, DriverSpec, LinkConfig
    from .transport import open_driver

    class GeneratorConfig(LinkConfig):
        visa: str | None = None

    def build(config, name, deps, env):
        def make(transport):
            return FunctionGenerator(transport, name=name, model=model)

        return open_driver(config, name, make)

    return DriverSpec(f"agilent-{model.lower()}", GeneratorConfig, build, (Waveform, WaveformState, Stoppable),
                      simulator="agilent-33220a", stop_rank=STOP_GENERATOR,
                      description=f"Agilent/Keysight {model} function generator (SCPI)")


SPEC_33220A = _spec("33220A")
SPEC_33500 = _spec("33500")
