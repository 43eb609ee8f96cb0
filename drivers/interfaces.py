"""Capabilities: the small typed interfaces that protocols and the engine program against.

One ``runtime_checkable`` Protocol per capability, SI units in every signature. A protocol asks
the run context for what it needs (``ctx.role("stage", Positioner)``); an instrument that lacks
the capability is a configuration error before anything moves. See docs/architecture.md for the
table of which driver provides which capability.
"""
from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Identified(Protocol):
    """Every instrument: what it is (model, serial, firmware, settings read at connect)."""

    def identity(self) -> dict: ...


@runtime_checkable
class Closeable(Protocol):
    def close(self) -> None: ...


@runtime_checkable
class QuietLink(Protocol):
    """A polled instrument whose link carries nothing unasked: ``check_quiet`` raises
    StaleReply when bytes wait on it (a duplicated or late reply that no later query would
    meet, say the echo of a setpoint left unread until the stop flushes it)."""

    def check_quiet(self) -> None: ...


@runtime_checkable
class Stoppable(Protocol):
    """Stops motion or output at once. Needs no reply from the instrument to be sent; raises
    InstrumentError when the stop could not be sent or was not confirmed."""

    def stop(self) -> None: ...


@runtime_checkable
class EmergencyStoppable(Protocol):
    """Has a stop that is a write only (PI ``#24``): safe to send from another thread while
    the link may be blocked in a read."""

    def emergency_stop(self) -> None: ...


@runtime_checkable
class Positioner(Protocol):
    """One axis, positions in m, speeds in m/s."""

    def move_to(self, position: float) -> None: ...
    def position(self) -> float: ...
    def on_target(self) -> bool: ...
    def set_velocity(self, velocity: float) -> None: ...
    def limits(self) -> tuple[float, float]: ...
    def halt(self) -> None: ...


@runtime_checkable
class TravelLimited(Protocol):
    """Controller-side soft limits (PI NLM/PLM): the controller itself refuses to go beyond
    them, whatever the link does."""

    def travel_limits(self) -> tuple[float, float]: ...
    def set_travel_limits(self, low: float, high: float) -> None: ...


@runtime_checkable
class Referenceable(Protocol):
    """An axis that needs a reference move before absolute moves (incremental encoders)."""

    def referenced(self) -> bool: ...
    def reference(self) -> None: ...


@runtime_checkable
class Servoed(Protocol):
    """A closed-loop axis whose servo is switched by command."""

    def servo(self, on: bool = True) -> None: ...
    def servo_on(self) -> bool: ...


@runtime_checkable
class DisplacementSensor(Protocol):
    def read(self) -> float: ...          # m


@runtime_checkable
class ForceSensor(Protocol):
    def read_force(self) -> float: ...    # N, on the upper solid along +z (Lambert 2010, sec. 4.1)


@runtime_checkable
class BeamForceSensor(Protocol):
    """A force read as a spring's deflection (cantilever beam): the deflection is a stream of
    its own, and the separation is corrected with it (Lambert 2010, sec. 5.2.1)."""

    def deflection(self) -> float: ...    # m
    def force_from_deflection(self, deflection: float) -> float: ...  # N


@runtime_checkable
class ChannelForceSensor(Protocol):
    """A force sensor on one channel of a BufferedInput: blocks of volts -> N."""

    channel: int

    def to_force(self, volts): ...
    def guard(self, forces) -> None: ...   # raises Overload beyond the rated trip level


@runtime_checkable
class ChannelDisplacementSensor(Protocol):
    """A displacement sensor on one channel of a BufferedInput: blocks of volts -> m."""

    channel: int

    def to_displacement(self, volts): ...


@runtime_checkable
class RatedForceSensor(Protocol):
    """A force sensor with a rated trip level (N): beyond it motion must stop."""

    name: str                   # the interlock that the rating sets names the sensor
    trip_level: float


@runtime_checkable
class Tareable(Protocol):
    def tare(self) -> float: ...          # the new zero, in the sensor's own unit


@runtime_checkable
class BufferedInput(Protocol):
    """Hardware-timed acquisition in blocks (DAQ card, DMM, simulated card)."""

    def start(self, rate: float, block_size: int) -> None: ...
    def read_block(self, timeout: float = 5.0): ...   # -> voltage_input.Block
    def stop(self) -> None: ...


@runtime_checkable
class StoredAcquisition(Protocol):
    """A sensor controller that samples into its own memory at a fixed period and is read
    out afterwards (Keyence LK-G storage: SW,CI/SW,CF, AQ, AS, AP, AN, AO)."""

    def set_sampling_period(self, period: float) -> float: ...
    def configure_storage(self, points: int) -> None: ...
    def storage_clear(self) -> None: ...
    def storage_start(self) -> None: ...
    def storage_stop(self) -> None: ...
    def storage_status(self) -> tuple[int, int]: ...
    def storage_download(self, output: int = 1): ...


@runtime_checkable
class Waveform(Protocol):
    """A sine source in volts (function generator)."""

    def sine(self, frequency: float, vpp: float, offset: float = 0.0) -> None: ...
    def output_on(self) -> bool: ...


@runtime_checkable
class HarmonicDrive(Protocol):
    """A sinusoidal displacement drive in m (generator + amplifier + piezo, or a PI wave
    generator): ``plan_sine`` checks a drive before any output (Lambert 2010, fig. 5.8)."""

    default_centre: float                 # m: where the drive is centred unless told

    def plan_sine(self, frequency: float, stroke_pp: float, mean_stroke: float | None = None) -> dict: ...
    def sine(self, frequency: float, stroke_pp: float, mean_stroke: float | None = None) -> dict: ...
    def stop(self) -> None: ...


@runtime_checkable
class WorldActions(Protocol):
    """A served simulated bench's world, which performs the operator's steps itself (dispense,
    hang a mass, release the shuttle) when told: ``action`` and its parameters (SI)."""

    def perform(self, action: str, params: dict) -> None: ...


@runtime_checkable
class Camera(Protocol):
    def grab(self): ...                   # -> camera.Frame with timestamp and pixel size


@runtime_checkable
class HumiditySensor(Protocol):
    """A humidity and temperature transmitter (Vaisala HMT330): relative humidity as a fraction
    of saturation (0..1) and the temperature in K, read together."""

    def read_humidity(self) -> tuple[float, float]: ...


@runtime_checkable
class FlowController(Protocol):
    """A mass-flow controller (Alicat): flows in m^3/s at the controller's standard conditions."""

    def set_flow(self, flow: float) -> None: ...
    def flow(self) -> float: ...


@runtime_checkable
class Valve(Protocol):
    """A valve switched by command (a solenoid valve on a relay): ``open_valve`` and
    ``close_valve`` are confirmed by reading the switch back, ``is_open`` reads it. A
    normally-closed valve closes without power, so its ``stop`` (Stoppable) is the close."""

    def open_valve(self) -> None: ...
    def close_valve(self) -> None: ...
    def is_open(self) -> bool: ...


@runtime_checkable
class OpticalLever(Protocol):
    """An optical lever: a laser reflected by a cantilever onto a quadrant photodiode, whose
    difference and sum voltages are two channels of a BufferedInput. ``signal`` is the
    difference normalised to a reference sum (V); ``sensitivity`` (V/m) turns it into the
    cantilever deflection; ``stiffness`` (N/m) into a force."""

    diff_channel: int
    sum_channel: int
    sensitivity: float
    stiffness: float

    def signal(self, diff, total): ...
    def read_signal(self) -> float: ...
    def calibrate(self, sensitivity: float | None = None, stiffness: float | None = None,
                  stiffness_std: float | None = None, source: str = "") -> None: ...


class MassReading(NamedTuple):
    """A balance reading: ``mass`` in kg, ``stable`` as the balance flags it, and the number
    and unit exactly as the balance sent them."""

    mass: float
    stable: bool
    value: float
    unit: str


@runtime_checkable
class Balance(Protocol):
    """A weighing balance (Mettler Toledo MT-SICS): the mass in kg and whether the balance
    calls it stable; ``stable=True`` waits for a stable weight."""

    def read_mass(self, stable: bool = False) -> MassReading: ...
    def zero(self) -> None: ...


CAPABILITIES: tuple[type, ...] = (
    Positioner, Referenceable, TravelLimited, Servoed, Stoppable, EmergencyStoppable,
    DisplacementSensor, ForceSensor,
    BeamForceSensor, ChannelForceSensor, ChannelDisplacementSensor, RatedForceSensor, Tareable, BufferedInput,
    StoredAcquisition, Waveform, HarmonicDrive, Camera,
    HumiditySensor, FlowController, Valve, OpticalLever, Balance,
)


def capabilities_of(instrument) -> list[str]:
    """The names of the capabilities an instrument object provides."""
    return [c.__name__ for c in CAPABILITIES if isinstance(instrument, c)]


def finite(value: float) -> bool:
    return bool(np.isfinite(value))


@runtime_checkable
class WaveformState(Protocol):
    """A function generator whose state is read back and whose output is switched by command
    (33220A ``FREQ?``, ``VOLT?``, ``OUTP ON|OFF``): a protocol checks what it set."""

    def frequency(self) -> float: ...     # Hz
    def amplitude(self) -> float: ...     # V peak to peak
    def set_amplitude(self, vpp: float) -> None: ...
    def output(self, on: bool) -> None: ...
    def output_on(self) -> bool: ...


@runtime_checkable
class Microphone(Protocol):
    """A measurement microphone (with its conditioning amplifier) on one channel of a
    BufferedInput: volts -> sound pressure in Pa through a sensitivity in V/Pa."""

    channel: int
    sensitivity: float                    # V/Pa, microphone and conditioning together

    def to_pressure(self, volts): ...     # Pa
    def read_pressure(self) -> float: ...  # Pa


CAPABILITIES = CAPABILITIES + (WaveformState, Microphone)
