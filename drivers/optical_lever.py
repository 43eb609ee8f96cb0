"""An optical lever: a laser reflected by an AFM cantilever onto a quadrant photodiode, whose
difference (top - bottom) and sum voltages come in on two channels of a voltage input
(Lambert 2010, sec. 5.4: a Thorlabs CPS198 laser reflected by the tip onto a Pacific Silicon
Sensor QP50-6SD2 photodiode).

The signal is the difference normalised to a reference sum, ``V = V_diff * sum_reference /
V_sum`` (V), so a change of laser power or of the spot's reflection leaves it unchanged; the
deflection is ``d = (V - zero) / sensitivity`` with the sensitivity in V/m (taken from the
constant-compliance slope of a force curve on a hard substrate, protocols/calibrate_lever.py).
The deflection is positive away from the substrate; the force on the tip (the upper solid)
along +z is then ``F = stiffness * d``: an adhesion bends the lever towards the substrate and
is negative (docs/design.md section 8).

ASSUMPTIONS

| what | value | source / how to override |
|---|---|---|
| laser on the diode | sum above ``min_sum`` (0.5 V) | none published for the QP50-6SD2 amplifier; ``min_sum`` |
| reference sum | 5 V | the bench's amplifier; ``sum_reference`` |
| stiffness uncertainty | the seed's 0.75-1.40 k_m range as a uniform spread | Lambert 2010 sec. 5.4; ``stiffness_std`` |
"""  # noqa: E501
from __future__ import annotations

import math

import numpy as np

from .errors import OutOfRange, ProtocolError


class OpticalLeverSensor:
    def __init__(self, ai, diff_channel: int = 0, sum_channel: int = 1, sensitivity: float = 3e7,
                 stiffness: float = 0.8, stiffness_std: float = 0.0, sum_reference: float = 5.0,
                 min_sum: float = 0.5, name: str = "lever", calibration: str = "nominal"):
        for key, value in (("sensitivity", sensitivity), ("stiffness", stiffness),
                           ("sum_reference", sum_reference), ("min_sum", min_sum)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: {key} must be positive, got {value!r}")
        if diff_channel == sum_channel:
            raise ValueError(f"{name}: the difference and sum channels must differ")
        self.ai, self.name = ai, name
        self.diff_channel, self.sum_channel = int(diff_channel), int(sum_channel)
        self.sensitivity, self.stiffness = float(sensitivity), float(stiffness)
        self.stiffness_std = float(stiffness_std)
        self.sum_reference, self.min_sum = float(sum_reference), float(min_sum)
        self.zero = 0.0
        self.calibration = {"sensitivity": calibration, "stiffness": calibration}

    # --- volts -> signal -> deflection -----------------------------------------------------
    def signal(self, diff, total):
        """Normalised difference (V) of difference and sum volts (arrays or numbers)."""
        if (isinstance(diff, float) and isinstance(total, float) and math.isfinite(diff)
                and math.isfinite(total) and total >= self.min_sum):
            # one good sample (a float, or numpy's float64, which is one): the arithmetic below
            # without numpy's per-call cost, paid thousands of times by a force curve
            return diff * self.sum_reference / total
        diff = np.asarray(diff, dtype=float)
        total = np.asarray(total, dtype=float)
        if not (np.all(np.isfinite(diff)) and np.all(np.isfinite(total))):
            raise ProtocolError(self.name, "non-finite photodiode voltage", "read",
                                f"diff {diff!r}, sum {total!r}"[:120])
        low = total < self.min_sum
        if np.any(low):
            raise OutOfRange(self.name, f"photodiode sum {float(np.min(total)):.3g} V below {self.min_sum:g} V: "
                             "laser off the diode (realign the lever)")
        return diff * self.sum_reference / total

    def read_signal(self) -> float:
        v = self.ai.read()
        return float(self.signal(v[self.diff_channel], v[self.sum_channel]))

    def to_deflection(self, signal):
        return (np.asarray(signal, dtype=float) - self.zero) / self.sensitivity

    def read(self) -> float:
        """Deflection in m (DisplacementSensor)."""
        return float(self.to_deflection(self.read_signal()))

    def deflection(self) -> float:
        return self.read()

    def force_from_deflection(self, deflection: float) -> float:
        return self.stiffness * deflection

    def read_force(self) -> float:
        return self.force_from_deflection(self.read())

    def tare(self, samples: int = 20) -> float:
        """Zero the signal (V) on ``samples`` readings of the free lever."""
        self.zero = float(np.mean([self.read_signal() for _ in range(samples)]))
        return self.zero

    def calibrate(self, sensitivity: float | None = None, stiffness: float | None = None,
                  stiffness_std: float | None = None, source: str = "") -> None:
        """Take measured values (from calibrate-lever or a calibration file)."""
        for key, value in (("sensitivity", sensitivity), ("stiffness", stiffness)):
            if value is not None:
                if not (math.isfinite(value) and value > 0):
                    raise ValueError(f"{self.name}: {key} must be positive, got {value!r}")
                setattr(self, key, float(value))
                self.calibration[key] = source or "measured"
        if stiffness_std is not None:
            self.stiffness_std = float(stiffness_std)

    def identity(self) -> dict:
        return {"instrument": self.name, "kind": "optical lever (quadrant photodiode)",
                "sensitivity": self.sensitivity, "stiffness": self.stiffness,
                "stiffness_std": self.stiffness_std, "sum_reference": self.sum_reference,
                "zero": self.zero, "calibration": dict(self.calibration),
                "channels": {"difference": self.diff_channel, "sum": self.sum_channel},
                "units": {"sensitivity": "V/m", "stiffness": "N/m", "zero": "V"},
                "input": self.ai.identity()}


def uniform_std(nominal: float, low: float = 0.75, high: float = 1.40) -> float:
    """Standard deviation of a stiffness known only to lie in [low, high] x nominal (uniform):
    Lambert 2010 sec. 5.4 gives (0.75 - 1.40) k_m from a 10 % thickness uncertainty."""
    return nominal * (high - low) / math.sqrt(12.0)


# --- registry -----------------------------------------------------------------------------------

def _spec():
    from typing import Annotated

    from capillab.quantities import Quantity

    from .interfaces import BeamForceSensor, DisplacementSensor, ForceSensor, OpticalLever, Tareable
    from .registry import DriverSpec, InstrumentConfig

    class LeverConfig(InstrumentConfig):
        input: str
        diff_channel: int = 0
        sum_channel: int = 1
        sensitivity: Annotated[float, Quantity("V/m", gt=0)]
        stiffness: Annotated[float, Quantity("N/m", gt=0)] = 0.8
        stiffness_std: Annotated[float, Quantity("N/m", ge=0)] | None = None
        sum_reference: Annotated[float, Quantity("V", gt=0)] = 5.0
        min_sum: Annotated[float, Quantity("V", gt=0)] = 0.5
        calibration_file: str | None = None

    def build(c, name, deps, env):
        std = uniform_std(c.stiffness) if c.stiffness_std is None else c.stiffness_std
        lever = OpticalLeverSensor(deps["input"], c.diff_channel, c.sum_channel, c.sensitivity, c.stiffness,
                                   std, c.sum_reference, c.min_sum, name=name)
        if c.calibration_file:
            table = env["load_calibration"](c.calibration_file).get("lever", {})
            if "sensitivity" not in table and "stiffness" not in table:
                raise ValueError(f"calibration file {c.calibration_file}: no [lever] sensitivity or stiffness")
            lever.calibrate(table.get("sensitivity"), table.get("stiffness"), table.get("stiffness_std"),
                            source=f"calibration file {c.calibration_file}")
        return lever

    return DriverSpec("optical-lever", LeverConfig, build,
                      (OpticalLever, DisplacementSensor, ForceSensor, BeamForceSensor, Tareable),
                      depends_on=("input",),
                      description="AFM cantilever on an optical lever "
                                  "(quadrant photodiode diff/sum on a voltage input)")


SPEC = _spec()
