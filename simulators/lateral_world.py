"""The physical world of the lateral-shuttle bench (Lambert 2010, sec. 5.3, 4.3.5-4.3.6).

A shuttle (mass m, on two beams of stiffness k_sh) carries the top pad; the bottom pad rides
on a stage that shifts it by e. The meniscus between the pads pulls the shuttle back with
the world's own restoring force (simulators.physics_lateral: the minimal surface's, from a
table of Surface Evolver runs shipped with the package; the analysis's eq. 4.58 is the
sheared cylinder, which is not a minimal surface) and shears the liquid, whose Couette flow
(4.49) the world integrates by finite differences in y (N nodes; the analysis uses Chebyshev
polynomials), advanced with the exact propagator of the linear system (matrix exponential
over a fixed step, input held over the step) plus the meniscus's nonlinear remainder. The
steps go in blocks: the block's response is a precomputed convolution (matrix powers and
the impulse response of the propagator), the nonlinear remainder converged by a few
fixed-point sweeps over the block, so the cost is a handful of numpy calls per block.
Its truth: k_c, the slope of its own force table at zero shift, and tau_c = -1 / Re(slowest
eigenvalue) of its own finite-difference system. Without liquid, the shuttle rings with a
small structural damping.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from capillab import clock as _clock
from capillab.analysis import liquids

from . import physics_lateral
from .history import History
from .kinematics import Axis


@dataclass
class LateralWorldConfig:
    pad_radius: float = 4.7e-3
    gap: float = 0.5e-3
    liquid: str | None = "R47V500"      # None: no meniscus (shuttle calibration)
    shuttle_mass: float = 14.8e-3
    shuttle_stiffness: float = 1.0
    structural_damping_time: float = 60.0     # s, the bare shuttle's ring-down
    nodes: int = 40
    dt: float = 2e-4
    stage_origin: float = 10e-3
    seed: int = 31


_PROPAGATORS: dict = {}


def _propagators(A: np.ndarray, dt: float, ix: int, K: int):
    """(E, Phi, E^k for k = 1..K, the impulse responses E^k Phi[:, ix + 1], the input-to-x
    matrix T, eigenvalues of A) of the system x' = A x + u: the exact zero-order-hold
    propagator, expm([[A, I], [0, 0]] dt) = [[E, Phi], [0, I]], and the block propagation built
    on it. They depend on A and dt alone and the matrix exponential is the world's dearest
    part to build: a world of the same parts (every run of a seed) takes them from the last
    ones made (read-only, shared)."""
    key = (A.shape, A.tobytes(), float(dt), ix, K)
    entry = _PROPAGATORS.get(key)       # one lookup: a world built in another thread may clear it
    if entry is None:
        size = A.shape[0]
        big = np.zeros((2 * size, 2 * size))
        big[:size, :size] = A * dt
        big[:size, size:] = np.eye(size) * dt
        full = expm(big)
        E, Phi = full[:size, :size], full[:size, size:]
        Ek = np.empty((K, size, size))
        G = np.empty((K, size))
        P, g = np.eye(size), Phi[:, ix + 1]
        for k in range(K):
            G[k] = g
            P = E @ P
            Ek[k] = P
            g = E @ g
        gx = G[:, ix]
        idx = np.arange(K)
        lag = idx[:, None] - idx[None, :]
        T = np.where(lag >= 0, gx[np.clip(lag, 0, K - 1)], 0.0)   # x_n = sum_j T[n-1, j] u_j
        lam = np.linalg.eigvals(A)
        for a in (E, Phi, Ek, G, T, lam):
            a.flags.writeable = False
        entry = (E, Phi, Ek, G, T, lam)
        if len(_PROPAGATORS) >= 8:
            _PROPAGATORS.clear()
        _PROPAGATORS[key] = entry
    return entry


class LateralWorld:
    def __init__(self, cfg: LateralWorldConfig | None = None, clock=_clock.now):
        self.cfg = cfg = cfg or LateralWorldConfig()
        self.clock = clock
        self.t0 = clock()
        self.t = 0.0
        self.lock = threading.RLock()
        self.stage = Axis(cfg.stage_origin, 0.5e-3, 5e-3, 0.0, 25e-3, referenced=False)
        self.extra_force = 0.0
        self.liq = liquids.liquid(cfg.liquid) if cfg.liquid else None
        n = cfg.nodes if self.liq else 1          # no liquid: no flow to resolve
        m, ksh = cfg.shuttle_mass, cfg.shuttle_stiffness
        if self.liq:
            R, h, g = cfg.pad_radius, cfg.gap, self.liq.surface_tension
            self._s, self._f, self.kc = physics_lateral.force_table(R, h, g, s_max=4 * R)
            self.kc_std = physics_lateral.small_shift_stiffness(R, h, g)[1]
            nu, mu, S = self.liq.viscosity / self.liq.density, self.liq.viscosity, math.pi * R * R
        else:
            self.kc, self.kc_std, nu, mu, S = 0.0, 0.0, 0.0, 0.0, 0.0
        dy = cfg.gap / n
        k_tot = ksh + self.kc
        c_struct = 2 * m / cfg.structural_damping_time
        size = (n - 1) + 2
        A = np.zeros((size, size))
        ix, iv = n - 1, n
        for i in range(n - 1):
            A[i, i] = -2 * nu / dy ** 2
            if i > 0:
                A[i, i - 1] = nu / dy ** 2
            if i < n - 2:
                A[i, i + 1] = nu / dy ** 2
        if n - 1 > 0:
            A[n - 2, iv] += nu / dy ** 2          # u(h) = v
        A[ix, iv] = 1.0
        A[iv, ix] = -k_tot / m
        shear = mu * S / (2 * dy) / m            # one-sided second-order u_y(h)
        A[iv, iv] = -3 * shear - c_struct / m
        if n > 1:
            A[iv, n - 2] += 4 * shear
        if n > 2:
            A[iv, n - 3] -= shear
        self.A = A
        self.E, self.Phi, self._Ek, self._G, self._T, lam = _propagators(A, cfg.dt, ix, self.BLOCK)
        slow = lam[np.argmax(lam.real)]
        self.X = np.zeros(size)
        self.ix, self.iv = ix, iv
        self.history = History(("x", "e"))
        self.history.append(0.0, x=0.0, e=0.0)
        tau = math.sqrt(m / k_tot)
        self.truth = {"method": physics_lateral.METHOD + "; Couette flow by finite differences in y, "
                                f"{n} nodes, exact zero-order-hold propagator in blocks",
                      "lateral_stiffness": self.kc, "lateral_stiffness_std": self.kc_std,
                      "tau_c": -1.0 / slow.real, "tau": tau,
                      "tau_d": -1.0 / slow.real / tau, "shuttle_stiffness": ksh, "shuttle_mass": m,
                      "regime": "underdamped" if abs(slow.imag) > 1e-9 else "overdamped"}

    # --- time ----------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock() - self.t0

    def shift(self, t: float) -> float:
        return self.stage.position(t) - self.cfg.stage_origin

    BLOCK = 100

    def _remainder(self, x, e):
        """Meniscus force beyond its linear part: F(s) + k_c s, s = x - e (vectorised)."""
        if not self.liq:
            return np.zeros_like(np.asarray(x, dtype=float))
        s = np.asarray(x, dtype=float) - e
        return np.interp(s, self._s, self._f) + self.kc * s

    def advance(self) -> None:
        self.advance_to(self.now())

    #: an idle span longer than IDLE_SPAN (s) is crossed in steps of 2**COARSE_DOUBLINGS fine
    #: steps (51 ms), all but its last FINE_TAIL
    IDLE_SPAN, COARSE_DOUBLINGS, FINE_TAIL = 1.0, 8, 0.1

    @property
    def COARSE(self) -> float:
        return self.cfg.dt * 2 ** self.COARSE_DOUBLINGS

    def _coarse_propagator(self):
        """The zero-order-hold propagator over a coarse step, from the fine one by doubling
        (E_2n = E_n E_n, Phi_2n = Phi_n + E_n Phi_n): a direct matrix exponential of the stiff
        system over 51 ms costs a second."""
        if getattr(self, "_coarse", None) is None:
            E, b = self.E.copy(), self.Phi[:, self.iv].copy()
            for _ in range(self.COARSE_DOUBLINGS):
                b = b + E @ b
                E = E @ E
            self._coarse = (E, b)
        return self._coarse

    def _cross_idle_span(self, target: float) -> None:
        """A served bench left alone: cross the span up to FINE_TAIL before ``target`` in COARSE
        steps while the stage rests (the linear part exact, the meniscus's small nonlinear
        remainder held over each step), so the first reply after an idle spell is not late;
        the last FINE_TAIL is left to the fine steps, which sensors sample."""
        end = target - self.FINE_TAIL
        if end - self.t < self.IDLE_SPAN or self.stage.moving(self.t) or self.stage.moving(end):
            return
        E, b = self._coarse_propagator()
        m = self.cfg.shuttle_mass
        for _ in range(int((end - self.t) / self.COARSE)):
            e = self.shift(self.t)
            u = (self.kc * e + float(self._remainder(self.X[self.ix], e)) + self.extra_force) / m
            self.X = E @ self.X + b * u
            self.t += self.COARSE
            self.history.append(self.t, x=float(self.X[self.ix]), e=e)

    def advance_to(self, target: float) -> None:
        with self.lock:
            self._cross_idle_span(target)
            dt, m = self.cfg.dt, self.cfg.shuttle_mass
            n_total = int(math.floor((target - self.t) / dt + 1e-9))
            while n_total > 0:
                n = min(n_total, self.BLOCK)
                n_total -= n
                t_mid = self.t + dt * (np.arange(n) + 0.5)
                e = np.array([self.shift(float(t)) for t in t_mid])
                X0 = self.X
                free = self._Ek[:n, self.ix, :] @ X0          # x at the end of each step, no input
                x_start = np.full(n, X0[self.ix])
                T = self._T[:n, :n]
                for _ in range(3):                             # fixed point on the small remainder
                    u = (self.kc * e + self._remainder(x_start, e) + self.extra_force) / m
                    x_end = free + T @ u
                    x_start[1:] = x_end[:-1]
                u = (self.kc * e + self._remainder(x_start, e) + self.extra_force) / m
                self.X = self._Ek[n - 1] @ X0 + self._G[n - 1::-1].T @ u
                times = self.t + dt * np.arange(1, n + 1)
                self.t = float(times[-1])
                self.history.extend(times, x=free + T @ u, e=e)

    def sample(self, times_mono: np.ndarray, what: str) -> np.ndarray:
        t = np.asarray(times_mono) - self.t0
        self.advance_to(float(np.max(t)) + self.cfg.dt)
        with self.lock:
            return self.history.at(t, what)

    # --- operator actions ------------------------------------------------------------------
    def release(self, displacement: float) -> None:
        """The operator holds the shuttle at ``displacement`` (liquid at rest), then lets go."""
        with self.lock:
            self.advance()
            self.X[:] = 0.0
            self.X[self.ix] = displacement
            # a sample taken at the very instant of the release sees the shuttle where it was let go
            self.history.set_last(x=displacement)

    def apply_force(self, force: float) -> None:
        """A known horizontal force on the shuttle (a proof mass over a pulley); 0 removes it."""
        with self.lock:
            self.advance()
            self.extra_force = force
