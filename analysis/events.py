"""Event kinds shared by protocols (which record them) and analyses (which read them).

An event is (time, kind, cycle, detail, value, units): numbers travel in ``value`` with their
``units``, never inside the detail text.
"""
from __future__ import annotations

from enum import Enum


class EventKind(str, Enum):
    START = "start"
    END = "end"
    STEP = "step"
    PROMPT = "prompt"
    PAUSE = "pause"
    RESUME = "resume"
    ABORT = "abort"
    FAULT = "fault"
    INTERLOCK = "interlock"
    INTERLOCKS = "interlocks"
    STOP = "stop"
    STOP_FAILED = "stop-failed"
    INVALID_SAMPLE = "invalid-sample"
    LINK_LOST = "link-lost"
    DRIVER_WARNING = "driver-warning"     # a driver recovered from a fault (a query asked again)
    RECONNECT = "reconnect"
    TARE = "tare"
    APPROACH = "approach"
    JUMP_IN = "jump-in"
    CONTACT = "contact"
    RETRACT = "retract"
    RUPTURE = "rupture"
    NO_RUPTURE = "no-rupture"
    RETRACTED = "retracted"
    FREQUENCY = "frequency"
    FREQUENCY_END = "frequency-end"
    BASELINE = "baseline"
    BASELINE_END = "baseline-end"
    REFERENCE_FRAME = "reference-frame"
    RELEASE = "release"
    RECORD = "record"
    RECORD_END = "record-end"
    REPEAT_END = "repeat-end"
    MASS = "mass"
    MASS_END = "mass-end"
    FORCE = "force"
    FORCE_END = "force-end"
    FRAME = "frame"

    def __str__(self) -> str:
        return self.value
