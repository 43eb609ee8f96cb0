"""Alicat mass-flow controllers (MC series) over their ASCII serial protocol.

Every command starts with the unit ID (``A``..``Z``) and ends with a carriage return; up to 26
units share a port, each answering only its own ID (Alicat MC-Series manual, "Polling Mode",
p. 36: "Each unit may be polled individually using the command (unit ID)<CR>"; Alicat,
"Serial communication tutorial", alicat.com knowledge base). Commands used here:

- ``<id><CR>``: poll the live data frame. For a controller the frame is
  ``<id> <abs pressure> <temperature> <volumetric flow> <mass flow> <setpoint> <gas>`` then any
  status codes (Alicat IM manual p. 10, "Data Format": "Single spaces separate each parameter,
  and each value is displayed in the chosen device engineering units"); the numat ``alicat``
  package (alicat/driver.py ``get``) reads the same six fields and strips the over-range codes
  ``MOV VOV POV TOV`` and ``LCK``.
- ``<id>S<value><CR>``: new setpoint as a floating-point number, answered by the data frame
  (MC-Series manual p. 43, "Command new setpoint: as[setpoint as floating point number]";
  Alicat Standard Devices manual, Rev. 0 Jan 2023, p. 32 "New setpoint: unit_id S
  setpoint_value"); numat ``alicat`` ``_set_setpoint`` checks field 5 of the reply against it.
- ``<id>HC`` hold the valve closed, ``<id>C`` cancel the hold (same p. 43 / p. 32).
- ``<id>VE``: firmware version (Alicat serial tutorial, "Query the current firmware version").

The safe state (docs/design.md section 8, issue 24): ``stop()`` sets the setpoint to the
bench file's ``safe_flow`` (default 0, no flow) and confirms it twice: the echoed frame of the
``S`` command and a fresh poll must both carry it; so the controller is ``Stoppable`` and the
engine stops it with every other output on any fault, and again after a reconnect. A
controller whose serial line is dead holds its last setpoint and nothing in software reaches
it: ``supply_valve`` names the shut-off valve on its gas supply (a normally-closed solenoid,
drivers/numato_relay.py), stopped after it; with that valve's close confirmed the controller
cannot flow, and the stop report says so.

A command the unit does not know is answered ``?`` (numat ``alicat``: "If a gas mix is not
successfully created, ? is returned"). Flows are in m^3/s at the unit's standard conditions at
this boundary; the wire carries the unit's engineering units.

ASSUMPTIONS

| what | value | source / how to override |
|---|---|---|
| engineering unit of the flow fields | SLPM | set at order time, not in the frame (``??D*`` would say); ``flow_unit`` |
| setpoint echo tolerance | 0.5 % of full scale | none published; a ramping unit answers its present setpoint |
| rejected command | ``?`` or ``<id> ?`` | numat ``alicat`` tests ``line == '?'`` |
| hold status code | ``HLD`` among the trailing codes | Alicat BC-series manual p. 10 lists ``[HLD]`` |
"""
from __future__ import annotations

import math
import re

from .errors import NUMBER, CommandRejected, LimitError, OutOfRange, ProtocolError
from .transport import Transport

FLOW_UNITS = {"SLPM": 1e-3 / 60.0, "SCCM": 1e-6 / 60.0, "SCCS": 1e-6, "SLPS": 1e-3}
OVER_RANGE = {"MOV": "mass flow", "VOV": "volumetric flow", "POV": "pressure", "TOV": "temperature"}
_ID = re.compile(r"^[A-Z]$")


def parse_frame(line: str, unit_id: str, name: str = "alicat", command: str | None = None) -> dict:
    """The controller's data frame as a dict in the unit's engineering units:
    pressure, temperature, volumetric_flow, mass_flow, setpoint, gas, status (list)."""
    tokens = line.split()
    if not tokens or tokens[0].upper() != unit_id:
        raise ProtocolError(name, f"reply is not from unit {unit_id}", command, line)
    if len(tokens) >= 2 and tokens[1] == "?":
        raise CommandRejected(name, "command not recognised", command, line)
    values = tokens[1:]
    numbers = []
    while values and NUMBER.fullmatch(values[0]):
        numbers.append(float(values.pop(0)))
    if len(numbers) < 5:
        raise ProtocolError(name, "data frame has fewer than five numbers (not a controller frame?)",
                            command, line)
    if not all(math.isfinite(v) for v in numbers):
        raise ProtocolError(name, "non-finite value in the data frame", command, line)
    if not values:
        raise ProtocolError(name, "data frame has no gas field", command, line)
    gas, status = values[0], [v.upper() for v in values[1:]]
    keys = ("pressure", "temperature", "volumetric_flow", "mass_flow", "setpoint")
    frame: dict[str, object] = dict(zip(keys, numbers[:5]))
    frame.update(gas=gas, status=status)
    return frame


class AlicatMFC:
    """One Alicat flow controller, addressed by its unit ID."""

    def __init__(self, transport: Transport, unit_id: str = "A", name: str = "alicat",
                 flow_unit: str = "SLPM", full_scale: float = 1e-3 / 60.0, safe_flow: float = 0.0):
        unit_id = unit_id.upper()
        if not _ID.match(unit_id):
            raise ValueError(f"{name}: unit ID must be one letter A-Z, got {unit_id!r}")
        if flow_unit not in FLOW_UNITS:
            raise ValueError(f"{name}: flow_unit must be one of {', '.join(FLOW_UNITS)}, got {flow_unit!r}")
        if not full_scale > 0:
            raise ValueError(f"{name}: full_scale must be positive, got {full_scale}")
        self.t, self.id, self.name = transport, unit_id, name
        self.flow_unit, self.unit_si = flow_unit, FLOW_UNITS[flow_unit]
        self.full_scale = float(full_scale)
        if not (math.isfinite(safe_flow) and 0.0 <= safe_flow <= self.full_scale):
            raise ValueError(f"{name}: safe_flow {safe_flow!r} m^3/s outside 0..full scale")
        self.safe_flow = float(safe_flow)
        self.firmware = self._line("VE")

    # --- wire ---------------------------------------------------------------------------
    def _line(self, command: str) -> str:
        wire = f"{self.id}{command}"
        self.t.check_quiet(wire.encode("ascii") + b"\r")     # no stale frame answers this one
        self.t.write(wire.encode("ascii") + b"\r")
        raw = self.t.read_until(b"\r")
        try:
            text = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise ProtocolError(self.name, "reply is not ASCII", wire, raw) from None
        if text == "?":
            raise CommandRejected(self.name, "command not recognised", wire, text)
        return text

    def poll(self) -> dict:
        """The live data frame (engineering units)."""
        return parse_frame(self._line(""), self.id, self.name, self.id)

    # --- flows in SI ----------------------------------------------------------------------
    def flow(self) -> float:
        """Mass flow, m^3/s at standard conditions; OutOfRange when the unit flags MOV."""
        frame = self.poll()
        if "MOV" in frame["status"]:
            raise OutOfRange(self.name, f"{OVER_RANGE['MOV']} over range (MOV)", self.id, " ".join(frame["status"]))
        return frame["mass_flow"] * self.unit_si

    def set_flow(self, flow: float) -> None:
        """New mass-flow setpoint (m^3/s, standard); refused beyond 0..full scale before
        anything is sent; the echoed setpoint must match within 0.5 % of full scale."""
        if not (math.isfinite(flow) and 0.0 <= flow <= self.full_scale * (1 + 1e-9)):
            raise LimitError(self.name, f"flow {flow!r} m^3/s outside 0..{self.full_scale:.4g} m^3/s")
        value = flow / self.unit_si
        command = f"S{value:.4f}"
        line = self._line(command)
        frame = parse_frame(line, self.id, self.name, self.id + command)
        tolerance = 0.005 * self.full_scale / self.unit_si
        if abs(frame["setpoint"] - value) > tolerance:
            raise CommandRejected(self.name, f"setpoint not taken (the unit reports {frame['setpoint']:g} "
                                  f"{self.flow_unit})", self.id + command, line)

    def setpoint(self) -> float:
        return self.poll()["setpoint"] * self.unit_si

    def check_quiet(self) -> None:
        """StaleReply when a frame waits unasked: a controller answers only when polled
        (Alicat IM manual, "Polling mode"), so any byte waiting is a duplicated or late frame."""
        self.t.check_quiet()

    def stop(self) -> None:
        """The safe state: the setpoint at ``safe_flow``, confirmed by the echo and by a fresh
        poll (within the echo tolerance); InstrumentError otherwise."""
        self.t.flush()                 # a stop goes out whatever was left on the link
        self.set_flow(self.safe_flow)
        got = self.setpoint()
        if abs(got - self.safe_flow) > 0.005 * self.full_scale:
            raise CommandRejected(self.name, f"stop not confirmed: the setpoint reads {got:.4g} m^3/s, "
                                  f"not the safe {self.safe_flow:.4g} m^3/s", self.id)

    def hold_closed(self) -> None:
        frame = parse_frame(self._line("HC"), self.id, self.name, self.id + "HC")
        if "HLD" not in frame["status"]:
            raise CommandRejected(self.name, "valve hold not confirmed (no HLD)", self.id + "HC")

    def cancel_hold(self) -> None:
        parse_frame(self._line("C"), self.id, self.name, self.id + "C")

    def identity(self) -> dict:
        return {"instrument": self.name, "model": "Alicat MC", "unit_id": self.id,
                "firmware": self.firmware, "flow_unit": self.flow_unit, "full_scale": self.full_scale,
                "units": {"full_scale": "m^3/s (standard)"}}

    def close(self) -> None:
        self.t.close()


# --- registry -----------------------------------------------------------------------------------

def _spec():
    from typing import Annotated, Literal

    from capillab.quantities import Quantity

    from .interfaces import FlowController, Stoppable
    from .registry import STOP_GENERATOR, DriverSpec, LinkConfig
    from .transport import open_driver

    class AlicatConfig(LinkConfig):
        unit_id: Literal["A", "B", "C", "D", "E", "F", "G", "H", "I", "J", "K", "L", "M",
                         "N", "O", "P", "Q", "R", "S", "T", "U", "V", "W", "X", "Y", "Z"] = "A"
        flow_unit: Literal["SLPM", "SCCM", "SCCS", "SLPS"] = "SLPM"
        full_scale: Annotated[float, Quantity("m^3/s", gt=0)] = 1e-3 / 60.0
        safe_flow: Annotated[float, Quantity("m^3/s", ge=0)] = 0.0        # the setpoint of the safe state (stop)
        # the instrument (a Valve) that shuts this controller's gas supply: when the
        # controller's own stop cannot be confirmed, that valve closed is its safe state
        supply_valve: str | None = None

    def build(config, name, deps, env):
        def make(transport):
            return AlicatMFC(transport, config.unit_id, name=name, flow_unit=config.flow_unit,
                             full_scale=config.full_scale, safe_flow=config.safe_flow)

        return open_driver(config, name, make)

    return DriverSpec("alicat-mc", AlicatConfig, build, (FlowController, Stoppable), simulator="alicat-mc",
                      stop_rank=STOP_GENERATOR,
                      description="Alicat MC mass-flow controller (ASCII serial, polled by unit ID)")


SPEC = _spec()
