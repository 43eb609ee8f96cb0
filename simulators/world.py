"""The physical world of the simulated pull-off bench (docs/design.md section 3).

A gripper (sphere of radius R) hangs from a vertical stage; below it a component lies on a
cantilever beam of stiffness k read by a displacement sensor. The liquid bridge between
sphere and component pulls with the world's own meniscus law (simulators.physics_axial:
the Laplace equation integrated in the height from the plane, family traced at fixed
volume, rupture at the fold), never the analysis solver. The liquid behaves as liquid:
- it sits as a drop on the sphere (and, after a rupture, a second one on the component); the
  bridge forms when the gap closes to the sum of the drops' heights (jump-in from geometry);
- the contact angles show hysteresis (Lambert 2010 sec. 6.2.4): advancing while the gap
  closes, receding while it opens (the stretched meniscus, Lambert 2010 sec. 4.3.3);
- it evaporates (simulators.physics_liquid), water fast, oils not at all;
- at rupture it splits at the neck of the last profile between the two solids.
The beam is integrated in time with its own overdamped dynamics (linearised implicit
Euler), so jump-in, snap-off and rupture come out of the dynamics.

Coordinates: stage position p (m, the controller's axis); the gap at zero deflection is
p - p_contact; the beam deflection d is positive upwards, so the gap is p - p_contact - d.
"""
from __future__ import annotations

import math
import threading
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from capillab import clock as _clock
from capillab.analysis import liquids

from . import physics_axial, physics_liquid
from .history import History
from .kinematics import Axis

#: the longest step (s) of the free beam's exact relaxation (the history's time resolution then)
FREE_STEP = 2e-3
#: m: a free beam this close to its rest deflection is at rest (the LK-G10 resolves 10 nm)
REST = 1e-10


@dataclass
class PullOffWorldConfig:
    sphere_radius: float = 0.5e-3
    volume: float = 5e-11
    liquid: str = "water"
    theta_sphere_deg: float = 30.0            # receding angles (the stretched meniscus)
    theta_plane_deg: float = 30.0
    theta_sphere_advancing_deg: float = 42.0  # advancing angles (the closing gap)
    theta_plane_advancing_deg: float = 42.0
    evaporation: bool = True
    beam_stiffness: float = 5.0               # the TRUE stiffness (the bench draws it off nominal)
    beam_time_constant: float = 1.0e-3
    contact_stiffness: float = 2.0e4
    contact_position: float = 5.0e-3
    stage_start: float = 5.6e-3
    stage_velocity: float = 1.0e-3
    stage_acceleration: float = 10e-3
    stage_low: float = 0.0
    stage_high: float = 25e-3
    fine_start: float = 0.0
    dt: float = 1e-3                 # s, the beam step while bridged or in contact (implicit Euler)
    seed: int = 12345


class _Branch:
    """F(D) of one contact-angle pair over a few volumes (world's own tables), interpolated in
    the gap scaled by each volume's rupture gap."""

    def __init__(self, radius, gamma, th1, th2, volumes):
        self.R, self.gamma = radius, gamma
        self.v = np.array(sorted(volumes))
        rows = [physics_axial.cached_sphere_plane_curve(v / radius ** 3, th1, th2) for v in self.v]
        self.u = np.linspace(0.0, 1.0, len(rows[0][0]))
        self.F = np.array([np.array(r[1]) for r in rows]) * gamma * radius
        self.rup = np.array([r[2] for r in rows]) * radius
        self.split = np.array([r[3] for r in rows])

    def _w(self, volume):
        if len(self.v) == 1:
            return 0, 0, 0.0
        lv = np.log(self.v)
        x = math.log(max(volume, 1e-30))
        i = int(np.clip(np.searchsorted(lv, x) - 1, 0, len(lv) - 2))
        return i, i + 1, (x - lv[i]) / (lv[i + 1] - lv[i])

    def rupture_gap(self, volume):
        i, j, w = self._w(volume)
        if len(self.v) == 1:
            return float(self.rup[0] * (volume / self.v[0]) ** (1 / 3))
        return float(math.exp((1 - w) * math.log(self.rup[i]) + w * math.log(self.rup[j])))

    def split_at(self, volume):
        i, j, w = self._w(volume)
        return float(np.clip((1 - w) * self.split[i] + w * self.split[j], 0.0, 1.0))

    def curve(self, volume):
        """(gaps, forces) at ``volume`` as Python lists, re-blended only when the volume has
        moved by more than 0.01 % (evaporation is slow; the beam loop calls this per step)."""
        key = round(math.log(max(volume, 1e-30)) * 1e4)
        if key != self._key:
            i, j, w = self._w(volume)
            rup = self.rupture_gap(volume)
            self._curve = (list(self.u * rup), list((1 - w) * self.F[i] + w * self.F[j]))
            self._key = key
        return self._curve

    _key = None

    def force(self, gap, volume):
        g, f = self.curve(volume)
        x = min(max(gap, 0.0), g[-1])
        k = min(max(bisect_right(g, x) - 1, 0), len(g) - 2)
        return f[k] + (f[k + 1] - f[k]) * (x - g[k]) / (g[k + 1] - g[k])

    def slope(self, gap, volume):
        g, f = self.curve(volume)
        x = min(max(gap, 0.0), g[-1])
        k = min(max(bisect_right(g, x) - 1, 0), len(g) - 2)
        return (f[k + 1] - f[k]) / (g[k + 1] - g[k])


class PullOffWorld:
    """World state advanced on demand to the current time of its clock."""

    def __init__(self, config: PullOffWorldConfig | None = None, clock=_clock.now):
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
        self.stretching = False
        self.v_sphere, self.v_plane = cfg.volume, 0.0     # liquid on each solid while apart
        self.volume = cfg.volume                          # the bridge's volume while bridged
        self._z_last = None
        self.events: list[tuple[float, str]] = []
        self.cycles: list[dict] = []
        self.history = History(("deflection",), keep=200000)
        self._tabulate()

    # --- the bridge force tables ---------------------------------------------------------
    def _tabulate(self) -> None:
        cfg = self.cfg
        gamma = self.liquid.surface_tension
        R, V = cfg.sphere_radius, cfg.volume
        rad = math.radians
        self.receding = _Branch(R, gamma, rad(cfg.theta_sphere_deg), rad(cfg.theta_plane_deg),
                                (V, 0.75 * V, 0.5 * V))
        self.advancing = _Branch(R, gamma, rad(cfg.theta_sphere_advancing_deg),
                                 rad(cfg.theta_plane_advancing_deg), (V,))
        self.rupture_gap = self.receding.rupture_gap(V)
        self.truth = {"method": physics_axial.METHOD_SPHERE_PLANE,
                      "pull_off_force": -self.receding.force(0.0, V),
                      "beam_stiffness": cfg.beam_stiffness, "rupture_gap": self.rupture_gap,
                      "surface_tension": gamma, "volume": V,
                      "theta_receding_deg": [cfg.theta_sphere_deg, cfg.theta_plane_deg],
                      "theta_advancing_deg": [cfg.theta_sphere_advancing_deg, cfg.theta_plane_advancing_deg],
                      "jump_in_gap": self.formation_gap(),
                      "cycles": self.cycles}

    def _branch(self):
        return self.receding if self.stretching else self.advancing

    def bridge_force(self, gap: float) -> float:
        """Capillary force on the upper solid (negative attractive) at ``gap``, for the liquid
        now in the bridge and the contact angles of the current motion."""
        return self._branch().force(gap, self.volume)

    def _bridge_slope(self, gap: float) -> float:
        return self._branch().slope(max(gap, 0.0), self.volume)

    def formation_gap(self) -> float:
        """The gap at which the drops on the two solids touch (spherical caps, advancing);
        recomputed when a drop's volume has moved by more than 1e-3 of itself (evaporation
        changes it by about 1e-5 between two calls; 1e-3 moves the jump-in gap by some 30 nm)."""
        key = (round(math.log(max(self.v_sphere, 1e-30)) * 1e3), round(math.log(max(self.v_plane, 1e-30)) * 1e3))
        if key != self._formation_key:
            cfg = self.cfg
            self._formation_key = key
            self._formation_gap = (
                physics_axial.spherical_drop_height(cfg.sphere_radius, self.v_sphere,
                                                    math.radians(cfg.theta_sphere_advancing_deg))
                + physics_axial.sessile_drop_height(self.v_plane, math.radians(cfg.theta_plane_advancing_deg)))
        return self._formation_gap

    _formation_key = None
    _formation_gap = 0.0

    # --- time --------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock() - self.t0

    def gripper(self, t: float) -> float:
        return self.stage.position(t) + self.fine.position(t)

    def gap(self) -> float:
        return self.gripper(self.t) - self.cfg.contact_position - self.deflection

    def _form(self, gap: float) -> None:
        self.bridged = True
        self.stretching = False
        self.volume = self.v_sphere + self.v_plane
        self.events.append((self.t, "bridge-formed"))
        self.cycles.append({"jump_in_gap": gap, "volume": self.volume})

    def _rupture(self) -> None:
        split = self.receding.split_at(self.volume)
        row = self.cycles[-1] if self.cycles else {}
        row.update({"volume_at_rupture": self.volume, "rupture_gap": self.receding.rupture_gap(self.volume),
                    "pull_off_force": -self.receding.force(0.0, row.get("volume_at_retract", self.volume)),
                    "transferred_fraction": split})
        self.v_plane, self.v_sphere = split * self.volume, (1.0 - split) * self.volume
        self.bridged = False
        self.events.append((self.t, "rupture"))

    def advance(self) -> None:
        """Integrate from the world's last time to the clock's now.

        While the bridge holds, or the solids touch, the beam is stepped at ``cfg.dt`` with the
        linearised implicit Euler rule (the bridge force is stiff near rupture). While the
        gripper is free the beam only relaxes, c d' = -k d - m g, which is integrated exactly over
        steps as long as the gripper cannot close the gap to the drops' jump-in distance within one
        (the fastest the stages can move): an idle second costs a few hundred steps, not ten
        thousand. Evaporation is slow: its rates are taken once per call."""
        with self.lock:
            target = self.now()
            if self.t >= target:
                return
            cfg = self.cfg
            k, c = cfg.beam_stiffness, cfg.beam_stiffness * cfg.beam_time_constant
            v_max = self.stage.velocity + self.fine.velocity
            rates = self._evaporation_rates()
            form_gap = None
            # the fine stage mostly rests: its position is then read once, not at every step
            fine = self.fine
            if fine.wave is None and not fine.moving(self.t) and not fine.moving(target):
                offset = fine.position(target) - cfg.contact_position
                position = self.stage.position
            else:
                offset, position = -cfg.contact_position, self.gripper
            z = position(self.t) + offset
            while self.t < target:
                gap = z - self.deflection
                free = not self.bridged and gap > 0.0
                if free:
                    if form_gap is None:
                        form_gap = self.formation_gap()
                    longest = FREE_STEP
                    if (abs(self.deflection + self.hung_mass * 9.81 / k) < REST
                            and not self.stage.moving(self.t) and not self.stage.moving(target)):
                        longest = target - self.t      # at rest and nothing moves: one exact step
                    dt = min(target - self.t, max(cfg.dt, 0.5 * (gap - form_gap) / v_max), longest)
                else:
                    dt = min(cfg.dt, target - self.t)
                self.t += dt
                z = position(self.t) + offset
                if self._z_last is not None and z != self._z_last:
                    opening = z > self._z_last
                    if opening and not self.stretching and self.bridged and self.cycles:
                        self.cycles[-1]["volume_at_retract"] = self.volume
                    self.stretching = opening
                self._z_last = z
                self._evaporate(dt, rates)
                gap = z - self.deflection
                if not self.bridged:
                    if form_gap is None:
                        form_gap = self.formation_gap()
                    if gap <= form_gap:
                        self._form(gap)
                elif self.stretching and gap > self.receding.curve(self.volume)[0][-1]:
                    self._rupture()
                    form_gap = None
                rest = -self.hung_mass * 9.81 / k
                if not self.bridged and gap >= 0.0:
                    # exact relaxation of the free beam towards its rest deflection
                    self.deflection = rest + (self.deflection - rest) * math.exp(-dt * k / c)
                else:
                    # force on the beam, upwards positive, and its derivative wrt the deflection
                    f, dfdd = -k * self.deflection - self.hung_mass * 9.81, -k
                    if self.bridged:
                        f -= self.bridge_force(gap)          # pull on the lower solid = -F_upper
                        dfdd += self._bridge_slope(gap)      # d(-F(z - d))/dd = F'(gap)
                    if gap < 0:
                        f += cfg.contact_stiffness * gap     # contact pushes the beam down
                        dfdd -= cfg.contact_stiffness
                    self.deflection += dt * f / (c + dt * max(-dfdd, 0.0))
                self.history.append(self.t, deflection=self.deflection)

    def _evaporation_rates(self) -> tuple[float, float, float]:
        """Volume lost per second by the bridge, the sphere's drop and the plane's drop now
        (recomputed when a volume has moved by 1e-4 of itself: the rate goes as V^(1/3))."""
        if not self.cfg.evaporation or self.liquid.name.lower() not in physics_liquid.VOLATILITY:
            return 0.0, 0.0, 0.0
        key = tuple(round(math.log(max(v, 1e-30)) * 1e4) for v in (self.volume, self.v_sphere, self.v_plane))
        if key != self._rates_key:
            rho, name = self.liquid.density, self.liquid.name
            rate = physics_liquid.evaporation_rate
            self._rates_key = key
            self._rates = (rate(name, rho, self.volume), rate(name, rho, self.v_sphere),
                           rate(name, rho, self.v_plane))
        return self._rates

    _rates_key = None
    _rates = (0.0, 0.0, 0.0)

    def _evaporate(self, dt: float, rates: tuple[float, float, float]) -> None:
        if self.bridged:
            self.volume = max(self.volume - dt * rates[0], 0.0)
        else:
            self.v_sphere = max(self.v_sphere - dt * rates[1], 0.0)
            self.v_plane = max(self.v_plane - dt * rates[2], 0.0)

    camera = None            # the side camera (simulators.pulloff_camera), when the bench has one

    def dry(self) -> None:
        """Operator action: the liquid is not dispensed yet, the camera sees the dry solids
        (the reference image); the world's liquid is untouched."""
        if self.camera is not None:
            self.camera.set_view("dry")

    def wet(self) -> None:
        """Operator action: the liquid is dispensed, the camera sees it."""
        if self.camera is not None:
            self.camera.set_view("wet")

    def hang_mass(self, mass: float) -> None:
        """A proof mass hung on the beam (an operator action); 0 takes it off."""
        with self.lock:
            self.advance()
            self.hung_mass = mass

    # the [sample] keys this world can change (an operator action between the runs of a
    # campaign); labels carry no physics
    SAMPLE_KEYS = ("liquid", "volume")
    SAMPLE_LABELS = ("name", "notes")

    def change_sample(self, **sample) -> None:
        """The operator puts another liquid or volume on the gripper (``[sample]`` keys, SI):
        the bridge tables are recomputed for it. A key this world does not model is refused,
        so a campaign never believes a factor was applied when it was not."""
        unknown = [k for k in sample if k not in self.SAMPLE_KEYS + self.SAMPLE_LABELS]
        if unknown:
            raise ValueError(f"the simulated pull-off world cannot change sample.{unknown[0]} "
                             f"(it models {', '.join(self.SAMPLE_KEYS)})")
        with self.lock:
            self.advance()
            if self.bridged:
                raise ValueError("the sample cannot change while the bridge holds")
            kept = {k: v for k, v in self.truth.items() if k in ("seed", "parts")}
            if sample.get("liquid"):
                self.liquid = liquids.liquid(sample["liquid"])
                self.cfg.liquid = self.liquid.name
            if sample.get("volume"):
                self.cfg.volume = float(sample["volume"])
            self.v_sphere, self.v_plane = self.cfg.volume, 0.0
            self.volume = self.cfg.volume
            self._tabulate()
            self.truth.update(kept)

    def deflection_at(self, times: np.ndarray) -> np.ndarray:
        """Beam deflection at past world times (interpolated in the history)."""
        with self.lock:
            return self.history.at(times, "deflection")
