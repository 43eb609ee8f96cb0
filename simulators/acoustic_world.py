"""The world of the acoustic wire-technique bench (Lambert 2010, sec. 5.5, figures 5.19-5.21).

A standing-wave levitator (source face at z = 0, plane reflector at z = L_r, horizontal axis)
runs in its third mode at 39.6 kHz; a steel sphere hangs in it on a nylon wire whose base rides
on a Newport stage along the axis. The world's physics is its own (never the analysis's):

- the field is an axisymmetric standing Bessel mode, p = P0 J0(k_r r) cos(k_z (L_r - z)),
  k_z = 3 pi / L_r (resonance of the third mode between the rigid faces), k_r^2 = k^2 - k_z^2
  (an exact Helmholtz solution; its node spacing pi / k_z is what the seed's 2.2 / 6.9 mm
  stable positions show, wider than lambda / 2);
- the axial radiation force on the rigid sphere (steel in air: immovable to 2e-4) comes from
  the exact scattered field (partial waves, s_n = -j_n'(ka) / h_n'(ka); the Bessel-beam
  expansion with P_n(k_z / k)) by integrating the time-averaged radiation stress
  <p^2> / (2 rho c^2) - rho <v^2> / 2 over the sphere's surface (Bruus, Lab Chip 12 (2012)
  1014, "Acoustofluidics 7", eq. 9; no ka << 1 assumption);
- the wire is a heavy inextensible string (catenary-like): horizontal tension T_h constant,
  vertical tension P_sphere + w s; its base-to-sphere offset is
  (T_h / w) [asinh((P_s + w L) / T_h) - asinh(P_s / T_h)], inverted in a table: no small-tilt
  linearisation, no P_wire / 2 rule (the analysis's eq. 5.2 is checked against it);
- the sphere's axial motion m z'' = F_ac(z) + F_wire - c z' is integrated in world time
  (classical Runge-Kutta, 10 ms steps, the base read at each stage's instant); a jump across
  an unstable zone comes out of the dynamics. A span over which the wire base stands still
  and the sphere is at rest (``REST``: its energy about the equilibrium bounds every later
  excursion below 1 nm) is not stepped: the sphere stays.

ASSUMPTIONS
| item | value | why |
|------|-------|-----|
| P0 (antinode amplitude) | chosen so the force amplitude is 7.5 uN (about 910 Pa) | the seed's maximum |F_ac| (sec. 5.5.1); its p = 852 Pa comes with Vandaele's FE model of the real levitator, which this ideal mode does not reproduce to better than 7 % |
| microphone | flush in the reflector (a pressure antinode): reads P0 | the seed's p is the field's amplitude |
| microphone output | DC volts = sensitivity x amplitude, 10 mV/Pa | an AC-DC conditioning amplifier; not in the seed |
| damping c | 30 % of critical at the first node | wire and air damping "damped vibrations" (sec. 5.5.1), not quantified |
| world clock | ``time_scale`` (20) x the wall clock for the sphere | keeps a CI run under 10 s; the stage keeps wall time |
| wire | nylon, rho 1140 kg/m3, d 74 um, L 183 mm | L from the seed's 10.8 uN at delta = 6 mm (eq. 5.2) |
| air | rho 1.204 kg/m3, c 343.2 m/s (20 C) | |
| drive | 33220A -> amplifier (gain 20) -> Langevin transducer; p = eta x gain x V_pp x H(f), H = 1 / sqrt(1 + Q^2 (f / f_r - f_r / f)^2) | the amplitude response of a driven resonance; a nominal 2 Vpp at f_r gives the nominal P0 |
| resonance | f_r drawn off 39.6 kHz (0.05 %), Q = 150 (bandwidth 264 Hz) | the seed fixes f = 39.6 kHz; Q of a loaded Langevin levitator, not in the seed |
| off-resonance field | the mode shape (k_z, k) kept at its nominal value; only the amplitude follows H(f) | a detuning within the bandwidth changes k by < 1 % |
| generator load | the amplifier input is high impedance: the true Vpp is the set one x (R + 50) / R when the 33220A's OUTP:LOAD is R, the set one when INF | 33220A User's Guide, OUTPut:LOAD (50 ohm source) |
| waveform | only the fundamental drives the resonance: x 1 (sine), 4 / pi (square), 2 / pi (ramp) | Fourier series; the harmonics fall far off resonance |
| transducer efficiency | drawn, 1 % | the drive's calibration; the protocol sets the pressure on the microphone |
| microphone | B&K Type 4138-like, 1 mV/Pa nominal (chart), true drawn 1.5 % off; conditioning gain 10 | the chart's uncertainty |
| LC-2440 on the wire base | mid-range at the plumb position, 0.3 mm/V, +-3 mm, saturates at +-10 V beyond; noise 0.2 um; analog scale taken as calibrated | seed sec. 5.5 (range 6 mm, 0.2 um); output beyond range not published |
"""  # noqa: E501
from __future__ import annotations

import functools
import math
import threading
import zlib
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np
from scipy.special import eval_legendre, spherical_jn, spherical_yn

from capillab import clock as _clock

from .faults import FaultableInstrument, frame_faults, spoil_frame

G = 9.81
#: m: a sphere whose remaining excursion (energy bound about its equilibrium) is below this is
#: at rest (the camera's tracker resolves 0.2 px, 5 um; the protocol's settle tolerance is 3 um)
REST = 1e-9
#: time steps (``dt``) between the checks for rest (0.1 s of world time)
REST_CHECK = 200
#: time steps (``dt``) per step of the classical Runge-Kutta method that integrates the sphere
#: (10 ms, w h ~ 0.18 at the first node; a sweep across a jump stays within 34 nm of the same
#: method at 0.5 ms, 2 nm once settled: the semi-implicit Euler at 0.5 ms it replaced was 8 um off)
RK4_STEPS = 20


@dataclass
class AcousticWorldConfig:
    frequency: float = 39.6e3
    reflector_distance: float = 13.7e-3
    mode: int = 3
    air_density: float = 1.204
    sound_speed: float = 343.2
    sphere_radius: float = 1.0e-3
    sphere_density: float = 7870.0
    wire_diameter: float = 74e-6
    wire_density: float = 1140.0
    wire_length: float = 0.183
    force_amplitude: float = 7.5e-6        # what the drive gives at nominal parts (seed)
    mic_sensitivity: float = 1e-3          # V/Pa (B&K Type 4138 nominal)
    mic_gain: float = 10.0                 # conditioning amplifier
    resonance_frequency: float = 39.6e3
    quality_factor: float = 150.0
    amplifier_gain: float = 20.0
    nominal_drive_vpp: float = 2.0         # generator setting giving the nominal P0 at f_r
    base_sensor_scale: float = 0.3e-3      # LC-2440 analog output, m/V
    damping_ratio: float = 0.3
    time_scale: float = 20.0
    dt: float = 5e-4


def _draw(seed: int, name: str, nominal: float, spread: float, truth: dict) -> float:
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    true = nominal * (1.0 + spread * float(np.clip(rng.standard_normal(), -2.5, 2.5)))
    truth[name] = {"nominal": nominal, "true": true}
    return true


def radiation_force(a, k, kz, zeta, P0, rho, c, n_theta=160):
    """Axial force (N, along +z) on a rigid immovable sphere of radius ``a`` whose centre is
    ``zeta`` = L_r - z from the reflector, in p = P0 J0(k_r r) cos(k_z zeta): the radiation
    stress of the exact total field integrated over the sphere (vectorised over ``zeta``)."""
    zeta = np.atleast_1d(np.asarray(zeta, float))
    x = k * a
    n_max = int(x + 12)
    mu, w = np.polynomial.legendre.leggauss(n_theta)
    sin = np.sqrt(1.0 - mu * mu)
    coefs, shapes, slopes = [], [], []
    for n in range(n_max):
        h_d = spherical_jn(n, x, True) + 1j * spherical_yn(n, x, True)
        s_n = -spherical_jn(n, x, True) / h_d
        total = spherical_jn(n, x) + s_n * (spherical_jn(n, x) + 1j * spherical_yn(n, x))
        # cos(k_z (zeta_c - r cos)) = [e^{i k_z zeta_c} e^{-i k_z r cos} + c.c.-like] / 2
        b_n = (np.exp(1j * kz * zeta) * (-1j) ** n + np.exp(-1j * kz * zeta) * (1j) ** n) / 2
        coefs.append(P0 * (2 * n + 1) * eval_legendre(n, kz / k) * total * b_n)
        Pn = eval_legendre(n, mu)
        dPn = n * (mu * Pn - eval_legendre(n - 1, mu)) / (mu * mu - 1.0) if n else 0.0 * mu
        shapes.append(Pn)
        slopes.append(-sin * dPn)
    # the partial waves summed at every (zeta, theta) as one matrix product
    coef = np.array(coefs).T
    p, dp = coef @ np.array(shapes, complex), coef @ np.array(slopes, complex)
    v_theta = dp / (1j * k * c * rho * a)
    stress = np.abs(p) ** 2 / (4 * rho * c * c) - rho * np.abs(v_theta) ** 2 / 4
    # the local polar axis (theta = 0) is +z: zeta = zeta_c - r cos(theta)
    return -2 * math.pi * a * a * (stress * mu[None, :]) @ w


# The radiation force tables depend on a handful of numbers (the seed's parts and the
# configuration), not on the run, and each sums some twenty partial waves over 160 polar
# angles at every point: a bench built again with the same seed (every run of a session, a
# served bench's restarts) takes them from the last ones made.
@functools.lru_cache(maxsize=16)
def _peak_unit_force(a, k, kz, rho, c) -> float:
    """The largest |force| over half a standing wave at P0 = 1 Pa (the drive's scale)."""
    return float(np.max(np.abs(radiation_force(a, k, kz, np.linspace(0, math.pi / kz, 9), 1.0, rho, c))))


@functools.lru_cache(maxsize=16)
def _unit_force_table(a, k, kz, L_r, rho, c) -> np.ndarray:
    """The force at P0 = 1 Pa on the grid z = linspace(0, L_r, 1201) (read-only: shared)."""
    table = radiation_force(a, k, kz, L_r - np.linspace(0.0, L_r, 1201), 1.0, rho, c)
    table.flags.writeable = False
    return table


class WireLaw:
    """Horizontal force of the heavy wire on the sphere for a base offset (base - sphere)."""

    def __init__(self, p_sphere: float, w: float, length: float):
        th = np.concatenate([[0.0], np.geomspace(1e-12, 2.0 * p_sphere, 4000)])
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.where(th > 0, th / w * (np.arcsinh((p_sphere + w * length) / np.maximum(th, 1e-300))
                                             - np.arcsinh(p_sphere / np.maximum(th, 1e-300))), 0.0)
        self.offset, self.tension = off, th
        # the same table as plain lists: the sphere's integration looks it up at every step
        self._off, self._ten = off.tolist(), th.tolist()

    def force(self, offset: float) -> float:
        return self.force_slope(offset)[0]

    def force_slope(self, offset: float) -> tuple[float, float]:
        """The force and its derivative in the offset (N, N/m): the table's linear
        interpolation (numpy.interp's, held at the last tension beyond the table)."""
        off, ten = self._off, self._ten
        x = -offset if offset < 0 else offset
        if x >= off[-1]:
            f, slope = ten[-1], 0.0
        else:
            j = bisect_right(off, x) - 1
            slope = (ten[j + 1] - ten[j]) / (off[j + 1] - off[j])
            f = slope * (x - off[j]) + ten[j]
        return (-f if offset < 0 else f), slope


class AcousticWorld:
    def __init__(self, cfg: AcousticWorldConfig, stage_axis, seed: int = 20100607, generator=None):
        """``generator``: the simulated 33220A whose live state (output, function, frequency,
        amplitude, load) drives the levitator; None: a fixed drive at the nominal P0."""
        self.cfg = cfg
        self.axis = stage_axis
        self.seed = seed
        self.generator = generator
        # the instruments' noise: drawn from the seed too, so one seed gives one run
        self.noise = np.random.default_rng([seed, zlib.crc32(b"instrument noise")])
        parts: dict = {}
        self.L_r = _draw(seed, "reflector_distance", cfg.reflector_distance, 0.002, parts)
        self.wire_length = _draw(seed, "wire_length", cfg.wire_length, 0.004, parts)
        self.radius = _draw(seed, "sphere_radius", cfg.sphere_radius, 0.0005, parts)
        self.mic_sensitivity = _draw(seed, "mic_sensitivity", cfg.mic_sensitivity, 0.015, parts)
        self.f_r = _draw(seed, "resonance_frequency", cfg.resonance_frequency, 5e-4, parts)
        self.efficiency = _draw(seed, "transducer_efficiency", 1.0, 0.01, parts)
        self.base_offset = _draw(seed, "base_offset", 1.0, 0.1, parts) * -1.5e-3   # stage 0 -> z
        rho, c = cfg.air_density, cfg.sound_speed
        self.k = 2 * math.pi * cfg.frequency / c
        self.kz = cfg.mode * math.pi / self.L_r
        a = self.radius
        self.p_sphere = 4 / 3 * math.pi * a ** 3 * (cfg.sphere_density - rho) * G
        self.mass = 4 / 3 * math.pi * a ** 3 * cfg.sphere_density
        self.w = math.pi * (cfg.wire_diameter / 2) ** 2 * (cfg.wire_density - rho) * G
        self.wire = WireLaw(self.p_sphere, self.w, self.wire_length)
        # drive level: nominal parts give the seed's force amplitude
        nominal_k = 2 * math.pi * cfg.frequency / c
        nominal_kz = cfg.mode * math.pi / cfg.reflector_distance
        unit = _peak_unit_force(cfg.sphere_radius, nominal_k, nominal_kz, rho, c)
        self.P0 = math.sqrt(cfg.force_amplitude / unit)
        self.pa_per_volt = self.P0 / (cfg.amplifier_gain * cfg.nominal_drive_vpp)
        self.z_grid = np.linspace(0.0, self.L_r, 1201)
        self.f_unit = _unit_force_table(a, self.k, self.kz, self.L_r, rho, c)
        self.f_grid = self.f_unit * self.P0 ** 2
        self._dz = float(self.z_grid[1] - self.z_grid[0])
        self._f_list = self.f_unit.tolist()          # looked up at every step of the sphere
        k_ac = 2 * self.kz * float(np.max(np.abs(self.f_grid)))
        self.damping = cfg.damping_ratio * 2 * math.sqrt((k_ac + self.p_sphere / self.wire_length) * self.mass)
        self.field_on = True               # the amplifier's power (operator actions levitator-on/off)
        self._p = self.drive_pressure()
        self._lock = threading.Lock()
        self._t_wall = _clock.now()
        self.z = self.base(self._t_wall)
        self.v = 0.0
        self._settle_static()
        nodes = self.L_r - (np.arange(cfg.mode) + 0.5) * math.pi / self.kz
        self.truth = {
            "method": "radiation stress of the exact partial-wave field on the rigid sphere, standing "
                      "Bessel mode; heavy-string wire; pendulum integrated in time",
            "pressure_amplitude": self.P0, "microphone_pressure": self.P0,
            "axial_wavenumber": self.kz, "wavenumber": self.k, "ka": self.k * a,
            "stable_positions": sorted(float(n) for n in nodes),
            "force_amplitude": float(np.max(np.abs(self.f_grid))),
            "force_table_z": self.z_grid[::4].tolist(), "force_table_f": self.f_grid[::4].tolist(),
            "wire_stiffness_small_tilt": self.wire.tension[50] / self.wire.offset[50],
            "wire_weight": self.w * self.wire_length, "sphere_weight": self.p_sphere,
            "base_offset": self.base_offset, "seed": seed, "parts": parts,
            "resonance_frequency": self.f_r, "quality_factor": cfg.quality_factor,
            "nominal_pressure_amplitude": self.P0,
        }
        self._truth_pressure(self._p)

    # --- drive ----------------------------------------------------------------------------
    def response(self, f: float) -> float:
        """|H(f)| of the levitator's resonance, 1 at f_r (a driven resonator's amplitude)."""
        if not f > 0:
            return 0.0
        q = self.cfg.quality_factor
        return 1.0 / math.sqrt(1.0 + (q * (f / self.f_r - self.f_r / f)) ** 2)

    def drive_pressure(self) -> float:
        """The antinode pressure amplitude P0 (Pa) the drive gives now: the generator's live
        state (output on, function, frequency, Vpp into its set load), the amplifier and the
        resonance; 0 with the amplifier or the generator's output off."""
        if not self.field_on:
            return 0.0
        g = self.generator
        if g is None:
            return self.P0
        if not g.output:
            return 0.0
        vpp = g.vpp if g.load > 1e30 else g.vpp * (g.load + 50.0) / g.load
        fundamental = {"SIN": 1.0, "SQU": 4.0 / math.pi, "RAMP": 2.0 / math.pi}.get(g.func, 0.0)
        return (self.efficiency * self.pa_per_volt * self.cfg.amplifier_gain * vpp * fundamental
                * self.response(g.freq))

    def _truth_pressure(self, p: float) -> None:
        """The truth follows the last field the sphere saw (the sweep's)."""
        if p <= 0:
            return
        f = self.f_unit * p * p
        self.truth.update({"pressure_amplitude": p, "microphone_pressure": p,
                           "force_amplitude": float(np.max(np.abs(f))), "force_table_f": f[::4].tolist()})
        g = self.generator
        if g is not None:
            self.truth["drive"] = {"frequency": g.freq, "vpp": g.vpp, "function": g.func, "load": g.load,
                                   "response": self.response(g.freq)}

    def pressure(self) -> float:
        p = self.drive_pressure()
        if p != self._p:
            self._p = p
            self._truth_pressure(p)
        return p

    # --- physics --------------------------------------------------------------------------
    def base(self, t: float) -> float:
        """The wire base's axial position in the levitator's frame (m)."""
        return self.axis.position(t) + self.base_offset

    def acoustic_force(self, z: float, p: float | None = None) -> float:
        return self._acoustic(z, self._p if p is None else p)[0]

    def _acoustic(self, z: float, p: float) -> tuple[float, float]:
        """The radiation force at ``z`` and its derivative in z (N, N/m), linear in the table."""
        if p <= 0:
            return 0.0, 0.0
        i = z / self._dz                              # the table starts at the source face, z = 0
        f = self._f_list
        if i <= 0 or i >= len(f) - 1:
            return 0.0, 0.0
        j = int(i)
        p2 = p * p
        return (f[j] + (f[j + 1] - f[j]) * (i - j)) * p2, (f[j + 1] - f[j]) / self._dz * p2

    def _forces(self):
        """F_ac(z) + F_wire(base - z) as a function of (z, base), the tables read inline."""
        p = self._p
        p2 = p * p if p > 0 else 0.0
        f, dz, last = self._f_list, self._dz, len(self._f_list) - 1
        off, ten = self.wire._off, self.wire._ten
        off_end, ten_end = off[-1], ten[-1]

        def force(z: float, b: float) -> float:
            i = z / dz
            if p2 > 0 and 0 < i < last:
                j = int(i)
                fa = (f[j] + (f[j + 1] - f[j]) * (i - j)) * p2
            else:
                fa = 0.0
            d = b - z
            x = -d if d < 0 else d
            if x >= off_end:
                fw = ten_end
            else:
                q = bisect_right(off, x) - 1
                fw = (ten[q + 1] - ten[q]) / (off[q + 1] - off[q]) * (x - off[q]) + ten[q]
            return fa - fw if d < 0 else fa + fw
        return force

    def _integrate(self, n: int, h: float, bases, stop_speed: float = -1.0) -> None:
        """``n`` classical Runge-Kutta steps of ``h`` (world s) of m z'' = F_ac(z) + F_wire(base
        - z) - c z'; ``bases``: one position for the whole stretch, or the base at every half
        step (2 n + 1 positions). The faces stop the sphere (inelastic) at the end of a step;
        ``stop_speed``: stop early once |v| falls below it."""
        force = self._forces()
        m, c = self.mass, self.damping
        lo, hi = self.radius, self.L_r - self.radius
        z, v = self.z, self.v
        b0 = b1 = b2 = bases
        one = not isinstance(bases, list)
        for k in range(n):
            if not one:
                b0, b1, b2 = bases[2 * k], bases[2 * k + 1], bases[2 * k + 2]
            a1 = (force(z, b0) - c * v) / m
            z2, v2 = z + 0.5 * h * v, v + 0.5 * h * a1
            a2 = (force(z2, b1) - c * v2) / m
            z3, v3 = z + 0.5 * h * v2, v + 0.5 * h * a2
            a3 = (force(z3, b1) - c * v3) / m
            z4, v4 = z + h * v3, v + h * a3
            a4 = (force(z4, b2) - c * v4) / m
            z += h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            if z < lo or z > hi:
                z = min(max(z, lo), hi)
                v = 0.0
            if abs(v) < stop_speed:
                break
        self.z, self.v = z, v

    def at_rest(self, base: float) -> bool:
        """The sphere will never leave its equilibrium for this base by more than ``REST``:
        with the local stiffness k = -dF/dz > 0 and the net force F, the energy k x^2 / 2 + m
        v^2 / 2 about the equilibrium (x = F / k) only decays (damped), so every later excursion
        is below sqrt((F / k)^2 + m v^2 / k)."""
        fa, dfa = self._acoustic(self.z, self._p)
        fw, dfw = self.wire.force_slope(base - self.z)
        k = dfw - dfa
        if not k > 0:
            return False
        x = (fa + fw) / k
        return x * x + self.mass * self.v * self.v / k < REST * REST

    def _settle_static(self) -> None:
        """At most 10 s (world) with the base where it is now, until the sphere stops."""
        h = RK4_STEPS * self.cfg.dt
        self._integrate(int(round(10.0 / h)), h, self.base(self._t_wall), stop_speed=1e-9)

    def _still(self, t: float) -> bool:
        """The base stands still from ``t`` to the end of the span (no wave, no profile left:
        later commands are after the span, earlier ones are over at ``t``)."""
        return self.axis.wave is None and not self.axis.moving(t)

    def advance(self, now: float | None = None) -> None:
        """Integrate the sphere from the last call to ``now`` (wall clock; time_scale x in world
        time), the wire base taken at each past instant of the span from the stage's trajectory
        (``Axis.position(t)``, which keeps the plan before a new move for the instants before it
        was commanded: the span usually starts before the protocol's next step). Once the base
        stands still, the sphere is checked for rest every ``REST_CHECK`` steps, and the rest
        of the span is skipped when it is."""
        with self._lock:
            now = _clock.now() if now is None else now
            span = now - self._t_wall
            if span <= 0:
                return
            self.pressure()                 # the drive's state for this span (it changes rarely)
            steps = min(int(math.ceil(span * self.cfg.time_scale / self.cfg.dt)), 40000)
            dt_wall = span / steps
            dt = self.cfg.dt if steps < 40000 else dt_wall * self.cfg.time_scale
            t0, i = self._t_wall, 0
            while i < steps:
                n = min(REST_CHECK, steps - i)
                ta, tb = t0 + i * dt_wall, t0 + (i + n) * dt_wall
                m = -(-n // RK4_STEPS)
                if self._still(ta):
                    bases = self.base(ta)
                    if self.at_rest(bases):
                        break
                else:                       # the base's trajectory is known at any instant
                    bases = [self.base(ta + (tb - ta) * j / (2 * m)) for j in range(2 * m + 1)]
                self._integrate(m, n * dt / m, bases)
                i += n
            self._t_wall = now

    def sphere(self) -> float:
        self.advance()
        return self.z

    def microphone_volts(self, t) -> np.ndarray:
        """The conditioning amplifier's detected level: true sensitivity x gain x P0 + noise."""
        p = self.pressure()
        return self.mic_sensitivity * self.cfg.mic_gain * (p + self.noise.normal(0.0, 2.0, len(t)))

    def base_sensor_volts(self, t) -> np.ndarray:
        """The LC-2440's analog output on the wire base: mid-range at the plumb position
        (``base_sensor_zero``, levitator frame), saturated at +-10 V beyond its +-3 mm."""
        t = np.asarray(t, dtype=float)
        x = np.array([self.base(ti) for ti in t]) - self.base_sensor_zero
        v = x / self.cfg.base_sensor_scale + self.noise.normal(0.0, 0.2e-6 / self.cfg.base_sensor_scale, len(t))
        return np.clip(v, -10.0, 10.0)

    base_sensor_zero = 0.0

    # --- operator actions -----------------------------------------------------------------
    def levitator_off(self):
        """The amplifier switched off (no field whatever the generator does)."""
        self.advance()
        self.field_on = False
        self.pressure()

    def levitator_on(self):
        self.advance()
        self.field_on = True
        self.pressure()


class SphereCamera(FaultableInstrument):
    """A side camera looking across the chamber: the source face (dark, left of its column),
    the reflector (dark, right) and the sphere as a dark disc, with sensor noise. Frames carry
    the nominal pixel size; the true one is drawn off it."""

    def __init__(self, world: AcousticWorld, pixel_size: float, true_pixel_size: float,
                 width: int = 640, height: int = 120, source_column: float = 40.3, name: str = "camera"):
        self.world, self.name = world, name
        self.pixel_size, self.true_pixel = pixel_size, true_pixel_size
        self.width, self.height, self.x0 = width, height, source_column
        self.rng = np.random.default_rng(world.seed + 7)
        self._cols = np.arange(width, dtype=np.float32)[None, :]
        self._rows = np.arange(height, dtype=np.float32)[:, None]
        self._n = 0
        self.faults = None

    def grab(self):
        from .camera_sim import _Frame

        hits = frame_faults(self.faults, self.name)
        t = _clock.now()
        self.world.advance(t)
        z = self.world.z
        bg, dark = 200.0, 20.0
        cx = self.x0 + z / self.true_pixel
        r = self.world.radius / self.true_pixel
        d = np.sqrt((self._cols - cx) ** 2 + (self._rows - self.height / 2) ** 2)
        cover = np.clip(r - d + 0.5, 0.0, 1.0)
        faces = np.clip(self.x0 - self._cols + 0.5, 0.0, 1.0) + np.clip(
            self._cols - (self.x0 + self.world.L_r / self.true_pixel) + 0.5, 0.0, 1.0)
        img = bg - (bg - dark) * np.clip(cover + faces, 0.0, 1.0)
        img = spoil_frame((img + self.rng.normal(0.0, 2.0, img.shape)).astype(np.float32), hits, self.rng)
        self._n += 2 if "drop" in hits else 1         # a dropped frame: the index skips one
        return _Frame(img, t, self.pixel_size, self._n - 1, {"truth": {"sphere": z}})

    def identity(self) -> dict:
        return {"instrument": self.name, "kind": "simulated levitator side camera", "width": self.width,
                "height": self.height, "pixel_size": self.pixel_size}

    def close(self) -> None:
        pass
