"""How fast the simulated benches run.

    python benchmarks/simulators.py            # both tables
    python benchmarks/simulators.py --runs     # only the whole runs
    python benchmarks/simulators.py --worlds   # only the worlds

1. Whole runs: every protocol on its in-process simulated bench, as ``capillab run PROTOCOL
   --sim --no-analyze`` runs it (simulated clock, drivers speaking their wire protocols over
   in-process links): the simulated seconds the run lasted, the wall seconds it took, and their
   ratio (above 1: faster than real time). Exit 1 if a run failed or none was measured.
2. Worlds alone: the CPU cost of each simulated world per simulated second, on a manual clock
   (the world's own computation; what the instruments and drivers add is in the whole runs).
"""
from __future__ import annotations

import time

import numpy as np


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def pull_off(seconds: float = 5.0) -> float:
    from capillab.simulators.world import PullOffWorld

    clock = Clock()
    w = PullOffWorld(clock=clock)                    # tables come from the disk cache
    c = w.cfg

    def run():
        w.stage.move(clock.t, c.contact_position - 20e-6)
        while clock.t < seconds / 2:
            clock.t += 0.01                          # instruments poll about every 10 ms
            w.advance()
        w.stage.move(clock.t, c.contact_position + 0.6e-3)
        while clock.t < seconds:
            clock.t += 0.01
            w.advance()
    return cpu(run) / seconds


def lateral(seconds: float = 10.0) -> float:
    from capillab.simulators.lateral_world import LateralWorld

    clock = Clock()
    w = LateralWorld(clock=clock)
    w.release(0.5e-3)

    def run():
        for k in range(1, int(seconds / 0.05) + 1):  # blocks of 50 ms, as the buffered input asks
            times = (k - 1) * 0.05 + np.arange(500) * 1e-4
            w.sample(times + w.t0, "x")
    return cpu(run) / seconds


def harmonic(seconds: float = 5.0, rate: float = 20e3) -> float:
    from capillab.simulators.daq_sim import force_sensor_channel
    from capillab.simulators.harmonic_world import HarmonicWorld, HarmonicWorldConfig

    class Gen:
        def voltage(self, t):
            return 5.0 + 0.5 * np.sin(2 * np.pi * 100.0 * np.asarray(t))

    w = HarmonicWorld(HarmonicWorldConfig(), Gen())
    ch = force_sensor_channel(w.bottom_force, 2.5e3, 2.5, lambda: rate, np.random.default_rng(0))

    def run():
        n = int(rate * 0.05)
        for k in range(int(seconds / 0.05)):
            ch(k * 0.05 + np.arange(n) / rate)
    return cpu(run) / seconds


def acoustic(seconds: float = 5.0) -> float:
    """acoustic-wire: the sphere's pendulum integrated as the camera polls it (every 10 ms),
    the stage moving, and the microphone level at the protocol's 1 kS/s."""
    from capillab.simulators.acoustic_world import AcousticWorld, AcousticWorldConfig
    from capillab.simulators.kinematics import Axis

    axis = Axis(0.0, 5e-3, 1.0, 0.0, 12e-3, referenced=False)
    w = AcousticWorld(AcousticWorldConfig(), axis)
    t0 = w._t_wall

    def run():
        axis.move(t0, 9.6e-3)
        for k in range(1, int(seconds / 0.01) + 1):
            w.advance(t0 + k * 0.01)
            w.microphone_volts(np.zeros(10))
    return cpu(run) / seconds


def capillary_rise(seconds: float = 2.0) -> float:
    """capillary-rise: the rise ODE and the contact search at the camera's 500 frames/s (the
    rendering of each frame is benchmarks/image.py's)."""
    from capillab.simulators.physics_parts import Parts
    from capillab.simulators.rise_world import RiseWorld, RiseWorldConfig

    clock = Clock()
    w = RiseWorld(RiseWorldConfig(), Parts(1), clock=clock)
    w.fill()
    w.stage.move(0.0, w.cfg.bath_offset - 0.2e-3)

    def run():
        for k in range(int(seconds * 500)):
            clock.t = k * 2e-3
            w.advance()
            w.state(clock.t)
    return cpu(run) / seconds


def afm(seconds: float = 2.0, rate: float = 1e5) -> float:
    """afm-pull-off / calibrate-lever: the tip's state and the lever's thermal motion (a
    second-order stochastic update per sample) at the thermal record's 100 kS/s, blocks of
    50 ms; the stage approaching."""
    from capillab.simulators.nano_world import NanoWorld

    clock = Clock()
    w = NanoWorld(clock=clock)
    ch = w.channels()
    w.stage.move(0.0, w.cfg.contact_position + 0.2e-6)
    n = int(rate * 0.05)

    def run():
        for k in range(int(seconds / 0.05)):
            t = w.t0 + k * 0.05 + np.arange(n) / rate
            clock.t = t[-1]
            ch["diff"](t)
            ch["sum"](t)
    return cpu(run) / seconds


def force_sensor(seconds: float = 1.0, rate: float = 500e3) -> float:
    """calibrate-force-sensor: load/release steps through the FT-S270 filter at 500 kS/s."""
    from capillab.simulators.daq_sim import Drift, force_sensor_channel
    from capillab.simulators.sensor_world import ForceProbeWorld

    clock = Clock()
    w = ForceProbeWorld(clock=clock)
    rng = np.random.default_rng(0)
    ch = force_sensor_channel(w.force, 2.5e3, 2.5, lambda: rate, rng, drift=Drift(0.5e-9, 1e-9, rng))
    n = int(rate * 0.025)

    def run():
        for k in range(int(seconds / 0.025)):
            clock.t = k * 0.025
            if k % 2 == 0:
                w.pluck(0.5e-3, 0.02, delay=0.0125)
            ch(k * 0.025 + np.arange(n) / rate)
    return cpu(run) / seconds


def shock(seconds: float = 2.0, rate: float = 4000.0) -> float:
    """shock-absorber: both contacts updated and both LC-2440 channels at the lasers' 4 kS/s,
    blocks of 50 ms."""
    from capillab.simulators.kinematics import Axis
    from capillab.simulators.shock_world import ShockWorld, ShockWorldConfig

    cfg = ShockWorldConfig()
    z = Axis(cfg.contact_z - 80e-6, 1e-3, 1.0, 0.0, 25e-3)
    x = Axis(cfg.contact_x - 80e-6, 1e-3, 1.0, 0.0, 25e-3)
    w = ShockWorld(cfg, z, x)
    n = int(rate * 0.05)

    def run():
        for _ in range(int(seconds / 0.05)):
            t = np.zeros(n)
            w.volts_z(t)
            w.volts_x(t)
    return cpu(run) / seconds


def gripper(seconds: float = 4.0) -> float:
    """contact-angle-hysteresis as its protocol runs it on the simulated bench: moves of 10 um
    at 100 um/s (the stage polled every 10 ms), 50 ms settle, five frames 20 ms apart; the
    world follows the bridge (RK4 in z, 4 um steps) when the stage moves or a frame is taken
    (the rendering is benchmarks/image.py's)."""
    from capillab.simulators.gripper_world import HysteresisWorld

    clock = Clock()
    w = HysteresisWorld(1, clock=clock)
    w.stage.move(0.0, w.substrate + 150e-6)
    clock.t = w.t0 + 1.0
    w.dispense()
    w.stage.velocity = 100e-6                        # the bench's protocol speed

    def run():
        t, sign = 1.0, -1.0
        while t < 1.0 + seconds:
            gap = w.stage.position(t) - w.substrate
            if gap < 60e-6 or gap > 220e-6:
                sign = -sign
            w.stage.move(t, w.stage.position(t) + sign * 10e-6)
            while w.stage.moving(t):
                t += 0.01
                w.advance()
            t += 0.05
            for _ in range(5):
                t += 0.02
                w.state(t)
    return cpu(run) / seconds


BENCHES = (("pull-off", pull_off), ("lateral", lateral), ("harmonic", harmonic), ("acoustic", acoustic),
           ("capillary-rise", capillary_rise), ("afm", afm), ("force-sensor", force_sensor), ("shock", shock),
           ("gripper", gripper))


def whole_runs(out_dir: str) -> int:
    """Each protocol on its simulated bench; returns the number of runs that failed."""
    import h5py

    from capillab import protocols
    from capillab.daq.session import RunRequest, run_session

    failed = measured = 0
    print(f"{'protocol':30s} {'bench':26s} {'simulated s':>11s} {'wall s':>8s} {'sim/wall':>9s}")
    for name in protocols.PROTOCOLS:
        bench = protocols.load(name).BENCH
        t0 = time.perf_counter()
        outcome = run_session(RunRequest(name, sim=True, out_dir=out_dir, analyze=False, assume_yes=True))
        wall = time.perf_counter() - t0
        if outcome.status != "completed":
            failed += 1
            print(f"{name:30s} {bench:26s} FAILED: {outcome.reason[:80]}")
            continue
        with h5py.File(outcome.run_file, "r") as f:
            simulated = float(f.attrs["duration"])
        measured += 1
        print(f"{name:30s} {bench:26s} {simulated:11.2f} {wall:8.2f} {simulated / wall:9.1f}")
    if not measured:
        print("nothing measured")
        return failed + 1
    return failed


def main() -> int:
    import argparse
    import logging
    import tempfile

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", action="store_true", help="only the whole runs")
    p.add_argument("--worlds", action="store_true", help="only the worlds")
    args = p.parse_args()
    logging.getLogger("capillab").setLevel(logging.WARNING)
    bad = 0
    if not args.worlds:
        with tempfile.TemporaryDirectory() as out:
            bad = whole_runs(out)
    if not args.runs:
        print()
        for name, fn in BENCHES:
            print(f"{name:15s} {fn():8.4f} CPU-s per simulated second (world alone)")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
