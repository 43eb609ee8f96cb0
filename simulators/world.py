"""The physical world of the simulated pull-off bench (DESIGN section 3).

A gripper (sphere of radius R) hangs from a vertical stage; below it a component lies on a
cantilever beam of stiffness k read by a displacement sensor. The liquid bridge between
sphere and component (constant volume, receding contact angles) pulls with the force of the
non-pinned meniscus solver (analysis.nonpinned, seed 4.2.3), tabulated once over the gap
up to its rupture distance. The beam is integrated in time with its own overdamped
dynamics (linearised implicit Euler), so jump-in, snap-off and rupture come out of the
dynamics rather than being scripted.

Coordinates: stage position p (m, the controller's axis); the gap at zero deflection is
p - p_contact; the beam deflection d is positive upwards, so the gap is p - p_contact - d.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from capillab.analysis import liquids, nonpinned

from .history import History
from .kinematics import Axis


@dataclass
class PullOffWorldConfig:
    sphere_radius: float = 0.5e-3
    volume: float = 5e-11
    liquid: str = "water"
    theta_sphere_deg: float = 30.0
    theta_plane_deg: float = 30.0
    beam_stiffness: float = 5.0
    beam_time_constant: float = 1.0e-3
    contact_stiffness: float = 2.0e4
    contact_position: float = 5.0e-3
    stage_start: float = 5.6e-3
    stage_velocity: float = 1.0e-3
    stage_acceleration: float = 10e-3
    stage_low: float = 0.0
    stage_high: float = 25e-3
    fine_start: float = 0.0
    dt: float = 1e-4
    seed: int = 12345


@lru_cache(maxsize=8)
def _force_table(radius, volume, gamma, theta1_deg, theta2_deg):
    """F(gap) of the non-pinned meniscus from contact to rupture (cached per sample)."""
    th1, th2 = math.radians(theta1_deg), math.radians(theta2_deg)
    sphere = nonpinned.Sphere(radius)
    rupture = nonpinned.rupture_distance(sphere, volume, gamma, th1, th2, tol=2e-3)
    gaps = np.linspace(0.0, rupture, 36)
    sols = nonpinned.force_distance(sphere, gaps, volume, gamma, th1, th2)
    good = [(float(g), float(s.force)) for g, s in zip(gaps, sols) if s is not None]
    return tuple(g for g, _ in good), tuple(f for _, f in good)


class PullOffWorld:
    """World state advanced on demand to the current time of its clock."""

    def __init__(self, config: PullOffWorldConfig | None = None, clock=time.monotonic):
        self.cfg = cfg = config or PullOffWorldConfig()
        self.clock = clock
        self.lock = threading.RLock()
        self.rng = np.random.default_rng(cfg.seed)
        self.liquid = liquids.liquid(cfg.liquid)
        self.t0 = clock()
        self.t = 0.0
        self.stage = Axis(cfg.stage_start, cfg.stage_velocity, cfg.stage_acceleration,
                          cfg.stage_low, cfg.stage_high, referenced=False)
        self.fine = Axis(cfg.fine_start, 100e-6, 10.0, 0.0, 200e-6, referenced=True)
        self.deflection = 0.0
        self.hung_mass = 0.0
        self.bridged = False
        self.events: list[tuple[float, str]] = []
        self.history = History(("deflection",), keep=200000)
        self._tabulate()

    # --- the bridge force table --------------------------------------------------------
    def _tabulate(self) -> None:
        cfg = self.cfg
        gamma = self.liquid.surface_tension
        gaps, forces = _force_table(cfg.sphere_radius, cfg.volume, gamma, cfg.theta_sphere_deg,
                                    cfg.theta_plane_deg)
        self.table_gap = np.array(gaps)
        self.table_force = np.array(forces)
        self.rupture_gap = float(self.table_gap[-1])
        # a drop hanging from the sphere touches the component a little before the rupture gap
        self.formation_gap = 0.5 * self.rupture_gap
        self.truth = {"pull_off_force": float(-self.table_force[0]), "beam_stiffness": self.cfg.beam_stiffness,
                      "rupture_gap": self.rupture_gap,
                      "surface_tension": gamma, "volume": cfg.volume}

    def bridge_force(self, gap: float) -> float:
        """Capillary force on the upper solid (negative attractive) at ``gap``."""
        return float(np.interp(max(gap, 0.0), self.table_gap, self.table_force))

    def _bridge_slope(self, gap: float) -> float:
        g = max(gap, 0.0)
        i = int(np.clip(np.searchsorted(self.table_gap, g) - 1, 0, len(self.table_gap) - 2))
        return (self.table_force[i + 1] - self.table_force[i]) / (self.table_gap[i + 1] - self.table_gap[i])

    # --- time --------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock() - self.t0

    def gripper(self, t: float) -> float:
        return self.stage.position(t) + self.fine.position(t)

    def gap(self) -> float:
        return self.gripper(self.t) - self.cfg.contact_position - self.deflection

    def advance(self) -> None:
        with self.lock:
            target = self.now()
            cfg = self.cfg
            c = cfg.beam_stiffness * cfg.beam_time_constant
            while self.t < target:
                dt = min(cfg.dt, target - self.t)
                self.t += dt
                z = self.gripper(self.t) - cfg.contact_position
                gap = z - self.deflection
                if not self.bridged and gap <= self.formation_gap:
                    self.bridged = True
                    self.events.append((self.t, "bridge-formed"))
                elif self.bridged and gap > self.rupture_gap:
                    self.bridged = False
                    self.events.append((self.t, "rupture"))
                # force on the beam, upwards positive, and its derivative wrt the deflection
                f, dfdd = -cfg.beam_stiffness * self.deflection - self.hung_mass * 9.81, -cfg.beam_stiffness
                if self.bridged:
                    f -= self.bridge_force(gap)          # pull on the lower solid = -F_upper
                    dfdd += self._bridge_slope(gap)      # d(-F(z - d))/dd = F'(gap)
                if gap < 0:
                    f += cfg.contact_stiffness * gap     # contact pushes the beam down
                    dfdd -= cfg.contact_stiffness
                self.deflection += dt * f / (c + dt * max(-dfdd, 0.0))
                self.history.append(self.t, deflection=self.deflection)

    def hang_mass(self, mass: float) -> None:
        """A proof mass hung on the beam (an operator action); 0 takes it off."""
        with self.lock:
            self.advance()
            self.hung_mass = mass

    def deflection_at(self, times: np.ndarray) -> np.ndarray:
        """Beam deflection at past world times (interpolated in the history)."""
        with self.lock:
            return self.history.at(times, "deflection")
