"""Experiment procedures, written against instrument interfaces and the run context.

Each module defines a protocol class with NAME, BENCH (the simulated bench it runs on),
SETTINGS (the schema), ``streams()`` (channel -> units), ``run(ctx)``, ``analyze(run)`` and
``summary(result)``; optionally ``hold``/``idle``/``resume`` for pauses.
"""
from __future__ import annotations

import importlib

from .views import LivePlot, Views

__all__ = ["PROTOCOLS", "SUMMARIES", "LivePlot", "Views", "load", "register", "summary"]

#: name -> "module:Class" in this package, or the class itself (``register``)
PROTOCOLS: dict = {
    "pull-off": "pull_off:PullOff",
    "harmonic": "harmonic:Harmonic",
    "lateral-static": "lateral:LateralStatic",
    "lateral-dynamic": "lateral:LateralDynamic",
    "calibrate-beam": "calibrations:CalibrateBeam",
    "calibrate-shuttle": "calibrations:CalibrateShuttle",
    "calibrate-camera": "calibrations:CalibrateCamera",
    "stream": "stream:Stream",
    "afm-pull-off": "nano_pull_off:AfmPullOff",
    "calibrate-lever": "calibrate_lever:CalibrateLever",
    "acoustic-wire": "acoustic_wire:AcousticWire",
    "capillary-rise": "capillary_rise:CapillaryRise",
    "calibrate-force-sensor": "calibrate_force_sensor:CalibrateForceSensor",
    "calibrate-flexure": "shock_absorber:CalibrateFlexure",
    "shock-absorber": "shock_absorber:ShockAbsorber",
    "contact-angle-hysteresis": "gripper:ContactAngleHysteresis",
    "gripper-feeding": "gripper:GripperFeeding",
    "calibrate-displacement-sensor": "calibrate_displacement_sensor:CalibrateDisplacementSensor",
    "granular-evaporation": "granular_evaporation:GranularEvaporation",
}

#: one or two whole sentences per protocol: what it does and what it gives (``capillab
#: protocols``, ``capillab run --help``); kept here so the help needs no protocol imported
SUMMARIES = {
    "pull-off": "Approach a wetted gripper to a component, dwell in contact, retract at constant speed "
                "until the bridge ruptures, N cycles: pull-off force and rupture distance per cycle, "
                "beside the non-pinned meniscus model (Lambert 2010, sec. 5.2.1, 5.4).",
    "harmonic": "Drive the top pad of a pinned bridge sinusoidally over a log-spaced frequency sweep: "
                "gain and phase of force over displacement, and the bridge's stiffness k, damping b and "
                "mass m fitted to them (Lambert 2010, sec. 5.2.2, 4.3.4).",
    "lateral-static": "Shift the bottom pad step by step under the shuttle: the meniscus's lateral "
                      "stiffness from the shuttle's displacement against the shift (Lambert 2010, sec. 5.3).",
    "lateral-dynamic": "Push the shuttle, release it and fit its ring-down, three times: the damping "
                       "time tau_d on the tau_d(alpha, m~) map (Lambert 2010, sec. 5.3).",
    "calibrate-beam": "The cantilever beam's stiffness from proof masses hung on it, with its "
                      "linearity; writes a calibration file a bench file can name (Lambert 2010, sec. 5.2.1).",
    "calibrate-shuttle": "The shuttle's stiffness from its free resonance with the known mass and from "
                         "a known force; their ratio gives the shuttle laser's analog scale (Lambert 2010, "
                         "sec. 5.3.1).",
    "calibrate-camera": "The camera's pixel size from frames of a slip gauge of known thickness "
                        "(Lambert 2010, sec. 5.3.2); writes a calibration file.",
    "stream": "Plain timed acquisition of chosen channels of a buffered input: exactly rate x "
              "duration samples per channel (the throughput path).",
    "afm-pull-off": "AFM pull-off force against humidity: the box brought to each humidity step and "
                    "held, then approach/retract cycles on the optical lever (Lambert 2010, sec. 5.4, "
                    "4.4.1).",
    "calibrate-lever": "An AFM cantilever on its optical lever: the sensitivity from a force curve on a "
                       "hard substrate and the stiffness by the thermal-noise method (Lambert 2010, sec. 5.4).",
    "acoustic-wire": "The axial acoustic radiation force on a sphere hung on a wire in a standing-wave "
                     "levitator, the wire base stepped along the axis (Lambert 2010, sec. 5.5).",
    "capillary-rise": "Lower a glass tube onto a bath and film the rise at high speed: h(t) and theta(t), "
                      "Jurin's height and eq. 6.17 fitted under each dynamic contact-angle law "
                      "(Lambert 2010, sec. 6.9.5).",
    "calibrate-force-sensor": "The FT-S270's own resonance and damping ratio from dry load/release "
                              "steps, and its sensitivity from proof masses (Lambert 2010, sec. 5.2.2).",
    "calibrate-flexure": "The two-axis flexure's stiffnesses, cross-talk and hysteresis from known "
                         "masses on each axis; writes a [flexure] calibration file (Lambert 2010, sec. 5.6.5).",
    "shock-absorber": "A watch shock absorber against the flexure's pivot: threshold force, spring "
                      "stiffness, hysteresis, recentring error and contact offset (Lambert 2010, sec. 5.6).",
    "contact-angle-hysteresis": "Advance then recede a gripper's contact line slowly: the advancing and "
                                "receding angles at the gripper face from the side camera (Lambert 2010, "
                                "sec. 6.2.4).",
    "gripper-feeding": "Dip a gripper into a liquid tank and withdraw it: the hanging drop's h/d, contact "
                       "angle and Bond number from the side camera (Lambert 2010, sec. 6.2.4).",
    "calibrate-displacement-sensor": "An analog displacement sensor's scale (m/V, an LC-2440) against a "
                                     "referenced stage's encoder; writes a calibration file.",
    "granular-evaporation": "A slope of partially wet grains drying on a balance, filmed from the side for hours: "
                            "W(t) from the weight and the fitted drying curve, the slope angle against W and "
                            "the times and W at which a layer falls (Lambert 2010, sec. 6.8.2).",
}


def summary(name: str, cls=None) -> str:
    """The protocol's summary: SUMMARIES, else the first sentence of its docstring."""
    if name in SUMMARIES:
        return SUMMARIES[name]
    import sys
    doc = (cls.__doc__ or sys.modules[cls.__module__].__doc__ or "") if cls is not None else ""
    para = " ".join(doc.strip().split("\n\n")[0].split())
    end = para.find(". ")
    return para if end < 0 else para[:end + 1]


def register(cls):
    """Make the protocol class ``cls`` known by its NAME, beside the modules of PROTOCOLS (a
    protocol defined outside this package: a lab's own, or a test's); returns ``cls``."""
    PROTOCOLS[cls.NAME] = cls
    return cls


def load(name: str):
    """The protocol class called ``name``; KeyError if there is none."""
    entry = PROTOCOLS[name]
    if isinstance(entry, type):
        return entry
    module, cls = entry.split(":")
    return getattr(importlib.import_module(f"capillab.protocols.{module}"), cls)
