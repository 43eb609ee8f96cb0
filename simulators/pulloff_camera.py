"""The side camera of the simulated pull-off bench: a back-lit view of the world's CURRENT
liquid bridge, rendered at every grab (simulators.render), with the volume the world holds
now and the contact angles of its current motion (advancing while the gap closed last,
receding while it opened: Lambert 2010 sec. 6.2.4), so the frames show the liquid as it
evaporates over a run. Before the liquid is dispensed (operator action ``dry``) the view
shows the solids alone; ``wet`` brings the liquid back into the view.

ASSUMPTIONS
| id | what | value | why |
|----|------|-------|-----|
| C1 | the solids in the view | two flat faces, full width | the image pipeline (analysis.image.measure) measures bridges between straight faces; the sphere's curved outline is not drawn |
| C2 | height between the faces | the world's gap plus the height the sphere's drop of the bridge's volume sticks out (physics_axial.spherical_drop_height, current angle) | puts the top face at the sphere's wetted height at contact, where the meniscus is seen; the bridge's volume and both contact angles are the world's |
| C3 | pixel size | drawn off the lens's nominal 2 um/px (physics_parts, 1 %) | the frames carry the nominal scale; the truth records the drawn one |
| C4 | frames while no bridge exists | the solids alone | a ruptured bridge leaves drops the pipeline does not measure in bridge mode |
"""  # noqa: E501
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import root

from . import physics_axial
from . import render as synth
from .camera_sim import SimulatedCamera

#: RK4 steps over the longest meridian a climb may follow (2.5 x (gap + contact radius))
CLIMB_STEPS = 600


def _meridian(r, psi, P):
    sp = math.sin(psi)
    return math.cos(psi), sp, P - sp / r, math.pi * r * r * sp


def _rk4(state, ds, P):
    """One classical RK4 step of the meridian (``_meridian``: r', z', psi', volume'), None
    where a stage's radius is not positive. Written out stage by stage: the camera takes some
    thousand of these per frame, and the calls and tuples of a generic step cost more than its
    arithmetic (the same operations in the same order: the same numbers)."""
    r, z, psi, v = state
    sin, cos, pi = math.sin, math.cos, math.pi
    half = 0.5 * ds
    s1 = sin(psi)
    c1, q1, w1 = cos(psi), P - s1 / r, pi * r * r * s1
    r2, p2 = r + half * c1, psi + half * q1
    if r2 <= 0:
        return None
    s2 = sin(p2)
    c2, q2, w2 = cos(p2), P - s2 / r2, pi * r2 * r2 * s2
    r3, p3 = r + half * c2, psi + half * q2
    if r3 <= 0:
        return None
    s3 = sin(p3)
    c3, q3, w3 = cos(p3), P - s3 / r3, pi * r3 * r3 * s3
    r4, p4 = r + ds * c3, psi + ds * q3
    if r4 <= 0:
        return None
    s4 = sin(p4)
    c4, q4, w4 = cos(p4), P - s4 / r4, pi * r4 * r4 * s4
    return (r + ds * (c1 + 2 * c2 + 2 * c3 + c4) / 6, z + ds * (s1 + 2 * s2 + 2 * s3 + s4) / 6,
            psi + ds * (q1 + 2 * q2 + 2 * q3 + q4) / 6, v + ds * (w1 + 2 * w2 + 2 * w3 + w4) / 6)


def climb(r_b: float, theta_b: float, P: float, h: float, keep: bool = False):
    """The meridian from the bottom contact (r_b, 0), leaving the face at ``theta_b`` through
    the liquid, with d psi/ds = P - sin(psi)/r, up to z = h: the end state (r, z, psi, volume)
    and, with ``keep``, the (z, r) points on the way. Classical fixed-step RK4 in arc length
    (the world's own integrator, some 200 times faster than an adaptive solver here, which the
    camera's budget of a few ms a frame needs); the last step is cut to end on z = h by
    Newton's rule on the step length. None if the curve pinches, loops or turns back."""
    psi0 = math.pi - theta_b
    ds = 2.5 * (h + r_b) / CLIMB_STEPS
    state = (r_b, 0.0, psi0, 0.0)
    zs, rs = [0.0], [r_b]
    for _ in range(CLIMB_STEPS):
        nxt = _rk4(state, ds, P)
        if nxt is None:
            return None
        if nxt[1] >= h:
            step = ds * (h - state[1]) / (nxt[1] - state[1])
            for _ in range(3):
                end = _rk4(state, step, P)
                if end is None:
                    return None
                slope = math.sin(end[2]) or 1e-12
                step -= (end[1] - h) / slope
            end = _rk4(state, step, P)
            if end is None:
                return None
            if keep:
                zs.append(end[1])
                rs.append(end[0])
            return end, (np.array(zs), np.array(rs))
        if nxt[0] < 1e-3 * r_b or nxt[1] < -1e-6 * h or abs(nxt[2] - psi0) > math.pi:
            return None
        state = nxt
        if keep:
            zs.append(state[1])
            rs.append(state[0])
    return None


def flat_bridge_profile(volume: float, gap: float, theta_top: float, theta_bottom: float,
                        guess: tuple[float, float] | None = None):
    """The zero-gravity bridge of ``volume`` between two parallel flat faces ``gap`` apart with
    the given contact angles (deg), all in px: (z, r, truth). The meridian is integrated up
    from the bottom contact (``climb``); the bottom wetted radius and the pressure are solved
    for the top angle and the volume (``guess``: a nearby solution, e.g. the last frame's).
    ValueError if no such bridge."""
    tb, tt = math.radians(theta_bottom), math.radians(theta_top)
    h = float(gap)

    def res(x):
        if x[0] <= 0:
            return [1.0, 1.0]
        out = climb(x[0], tb, x[1], h)
        if out is None:
            return [1.0, 1.0]
        e = out[0]
        return [e[2] - tt, e[3] / volume - 1.0]

    r0 = math.sqrt(volume / (math.pi * h))
    starts = ([guess] if guess is not None else []) + [(r0, -(math.cos(tt) + math.cos(tb)) / h + 1.0 / r0)]
    for start in starts:
        sol = root(res, start, method="hybr", options={"xtol": 1e-12})
        if sol.success and max(abs(v) for v in res(sol.x)) <= 1e-7:
            break
    else:
        raise ValueError(f"no flat-face bridge of {volume:.4g} px^3 at {gap:.4g} px "
                         f"({theta_top:.3g}/{theta_bottom:.3g} deg)")
    r_b, P = float(sol.x[0]), float(sol.x[1])
    e, (z, r) = climb(r_b, tb, P, h, keep=True)
    truth = {"gap": h, "volume": float(e[3]), "theta_top": math.degrees(e[2]), "theta_bottom": theta_bottom,
             "r_top": float(e[0]), "r_bottom": r_b, "pressure": P}
    order = np.argsort(z, kind="stable")
    return z[order], r[order], truth


class PullOffCamera(SimulatedCamera):
    """Renders the pull-off world's bridge at each ``grab`` (a few frames per cycle: each
    grab solves the meniscus and renders the scene, some 0.1-0.3 s). Sensor noise, the
    ``gauge`` view (the 1 mm slip gauge, for calibrating the scale) and the faults
    (simulators/faults.py: nan, out-of-range, garble, drop, slow, delay, stall, close) are
    simulators.camera_sim's."""

    def __init__(self, world, pixel_size: float, nominal_pixel_size: float, width: int = 640,
                 height: int = 480, blur: float = 1.5, noise: float = 0.01, seed: int = 43,
                 name: str = "camera"):
        super().__init__(synth.Scene(width=width, height=height, blur=blur, noise=noise), pixel_size=pixel_size,
                         name=name, seed=seed)
        self.world = world
        self.pixel_size = nominal_pixel_size      # the lens's nominal scale, not calibrated
        self.width, self.height = width, height
        self.frames: list[dict] = []             # the truth of every frame, in SI (world.truth)
        self._last = None                        # the last bridge solved: (r_b, P, angles), a start

    def state(self) -> dict:
        """What the camera sees now, from the world (SI): bridged or not, gap, volume, angles."""
        w = self.world
        with w.lock:
            w.advance()
            cfg = w.cfg
            if w.stretching:
                top, bottom = cfg.theta_sphere_deg, cfg.theta_plane_deg
            else:
                top, bottom = cfg.theta_sphere_advancing_deg, cfg.theta_plane_advancing_deg
            return {"t": w.t, "bridged": bool(w.bridged), "gap": float(w.gap()),
                    "volume": float(w.volume if w.bridged else w.v_sphere + w.v_plane),
                    "theta_top": top, "theta_bottom": bottom, "receding": bool(w.stretching)}

    def _clean(self, view: str):
        """The noiseless image of the world now (the base class adds the sensor noise)."""
        if view == "gauge":
            return super()._clean(view)
        st = self.state()
        k = self.true_pixel_size
        cap = physics_axial.spherical_drop_height(self.world.cfg.sphere_radius, st["volume"],
                                                  math.radians(st["theta_top"]))
        h = (max(st["gap"], 0.0) + cap) / k
        scene = synth.Scene(**{**self.scene.__dict__, "gap": h, "noise": 0.0})
        truth = {"view_gap": h * k, "pixel_size": k}
        wet = view == "wet" and st["bridged"]
        if wet:
            v_px = st["volume"] / k ** 3
            same_angles = self._last is not None and self._last[2] == (st["theta_top"], st["theta_bottom"])
            guess = self._last if same_angles else None
            z, r, tr = flat_bridge_profile(v_px, h, st["theta_top"], st["theta_bottom"],
                                           guess=None if guess is None else guess[:2])
            self._last = (tr["r_bottom"], tr["pressure"], (st["theta_top"], st["theta_bottom"]))
            scene.profile = (z, r, tr)
            truth.update({"volume": tr["volume"] * k ** 3, "contact_angle_top": tr["theta_top"],
                          "contact_angle_bottom": tr["theta_bottom"], "r_bottom": tr["r_bottom"] * k})
        img, _ = synth.render(scene, wet=wet)
        truth.update({key: st[key] for key in ("t", "bridged", "gap", "receding")}, view=view,
                     index=len(self.frames), world_volume=st["volume"])
        self.frames.append(truth)
        return img, truth

    def grab(self):
        frame = super().grab()
        # the world is integrated on demand: catch up the rendering time here, not inside the
        # next instrument reply (thousands of beam steps that could outlast its link timeout)
        self.world.advance()
        return frame

    def identity(self) -> dict:
        return {"instrument": self.name, "kind": "simulated back-lit side camera (pull-off bench)",
                "width": self.width, "height": self.height, "pixel_size": self.pixel_size}
