"""The capillary-rise bench's high-speed camera: a back-lit side view of the vertical tube
over its bath (Lambert 2010, sec. 6.9.5: "imaged with a high speed camera"), rendered from
the world's state at each frame's exposure time.

Rendering (``render_tube``, scene in pixels, rows down): the glass walls are grey bands
either side of the bore (transmission 0.3), the liquid (in the bath and in the bore) lets
0.35 of the light through; the meniscus in the bore is the silhouette of a spherical cap
meeting the wall at the dynamic angle theta (cap radius a / cos theta for a bore radius a:
planar-silhouette model, refraction by the round glass neglected). Coverage is exact from the
signed distance to each boundary, then Gaussian blur, uneven lighting and sensor noise. An
exposure during which the apex moves more than 0.3 px is the mean of three sub-exposures.

The camera runs free at its true frame period: frame k is exposed at t0 + k T. ``grab()``
hands out the next frame (the camera's memory holds ``depth`` frames: a reader that falls
further behind loses the oldest ones, the index jumps); a reader ahead of the camera waits for
the exposure. The time stamp is the exposure instant plus the host's time-stamping jitter.

ASSUMPTIONS
| item | value | why |
|---|---|---|
| frame rate | 500 frames/s at a 64 x 320 px region of interest | a high-speed camera's reduced ROI (assumed) |
| exposure | 200 us | back-lit, bright field (assumed) |
| memory | 4096 frames | camera-side buffer (assumed) |
| blur, noise | 1.0 px, 1 % of the contrast | as simulators.render's scenes |

Faults (simulators/faults.py ``frame_faults`` / ``spoil_frame``, as every in-process camera)
per ``grab``: ``close`` (ConnectionError), ``stall`` (TimeoutError after ``by``), ``drop`` (a
frame lost), ``slow``/``delay``, ``nan`` / ``out-of-range`` (a 16 x 16 patch, ``repeat``: the
frame), ``garble`` (a 16-row band, ``repeat``: the frame).
"""
from __future__ import annotations

import math

import numpy as np

from capillab import clock as _clock

from .camera_sim import _Frame
from .faults import FaultableInstrument, frame_faults, spoil_frame

T_LIQUID = 0.35
T_WALL = 0.3


_STATIC: dict = {}


def _static(width, height, axis, bore, outer, bath_row, end_row, lighting):
    """The parts of a frame that do not depend on the meniscus (cached: the tube stands still
    during a rise): lighting, wall transmission, bath coverage."""
    key = (width, height, round(axis, 6), round(bore, 6), round(outer, 6), round(bath_row, 6), round(end_row, 4),
           lighting)
    if key not in _STATIC:
        if len(_STATIC) > 64:
            _STATIC.clear()
        u = np.arange(width, dtype=np.float64)[None, :]
        v = np.arange(height, dtype=np.float64)[:, None]
        x = np.abs(u - axis)
        c_wall = (np.clip(0.5 + (x - bore), 0.0, 1.0) * np.clip(0.5 + (outer - x), 0.0, 1.0)
                  * np.clip(0.5 + (end_row - v), 0.0, 1.0))
        wall = 1.0 - c_wall * (1.0 - T_WALL)
        c_bath = np.clip(0.5 + (v - bath_row), 0.0, 1.0) * np.ones((1, width))
        light = 1.0 + lighting * (0.5 * (u / width - 0.5) + 0.5 * (v / height - 0.5))
        _STATIC[key] = (wall.astype(np.float32), c_bath.astype(np.float32), light.astype(np.float32))
    return _STATIC[key]


def render_tube(width: int, height: int, axis: float, bore: float, outer: float, bath_row: float,
                end_row: float, apex_row: float | None, theta_deg: float, blur: float = 1.0,
                noise: float = 0.01, rng=None, background: float = 200.0, dark: float = 20.0,
                lighting: float = 0.1) -> tuple[np.ndarray, dict]:
    """One back-lit frame (float32) and its truth (rows and columns are pixel-centre
    indices; ``apex_row`` None: no liquid in the tube)."""
    import cv2

    wall, c_bath, light = _static(width, height, axis, bore, outer, bath_row, end_row, lighting)
    c_liq = c_bath.copy()
    truth = {"bath_row": bath_row, "axis": axis, "bore_radius": bore, "end_row": end_row, "liquid": False}
    if apex_row is not None:
        j0, j1 = max(int(math.floor(axis - bore - 1)), 0), min(int(math.ceil(axis + bore + 1)) + 1, width)
        x = np.abs(np.arange(j0, j1, dtype=np.float64) - axis)[None, :]
        v = np.arange(height, dtype=np.float64)[:, None]
        kappa = math.cos(math.radians(theta_deg)) / bore           # 1 / cap radius, px^-1
        xx = np.minimum(x, bore)
        root = np.sqrt(np.maximum(1.0 - (kappa * xx) ** 2, 0.0))
        cap = kappa * xx * xx / (1.0 + root)
        slope = np.where(root > 1e-9, kappa * xx / np.maximum(root, 1e-9), 1e3)
        d = (v - (apex_row - cap)) / np.sqrt(1.0 + slope ** 2)
        col = np.clip(0.5 + d, 0.0, 1.0) * np.clip(0.5 + (bore - x), 0.0, 1.0)
        c_liq[:, j0:j1] = np.maximum(c_liq[:, j0:j1], col)
        cl = apex_row - kappa * bore * bore / (1.0 + math.sqrt(max(1.0 - (kappa * bore) ** 2, 0.0)))
        truth.update(liquid=True, apex_row=apex_row, contact_line_row=cl, contact_angle=theta_deg,
                     apex_height_px=bath_row - apex_row, contact_line_height_px=bath_row - cl)
    trans = (1.0 - c_liq * np.float32(1.0 - T_LIQUID)) * wall
    img = np.float32(background) * light * (np.float32(dark / background) + np.float32(1.0 - dark / background) * trans)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        img += (rng.standard_normal(img.shape, dtype=np.float32) * np.float32(noise * (background - dark)))
    return img, truth


class RiseCamera(FaultableInstrument):
    def __init__(self, world, pixel_size: float, nominal_pixel_size: float, period: float,
                 width: int = 64, height: int = 320, bath_row: float = 300.3, exposure: float = 200e-6,
                 jitter: float = 20e-6, depth: int = 4096, name: str = "camera", seed: int = 7):
        self.world, self.name = world, name
        self.true_pixel_size, self.pixel_size = pixel_size, nominal_pixel_size
        self.period, self.exposure, self.jitter, self.depth = period, exposure, jitter, depth
        self.width, self.height, self.bath_row = width, height, bath_row
        self.axis = (width - 1) / 2 + 0.37
        self.rng = np.random.default_rng(seed)
        self.t0 = world.t0                       # the camera's first exposure, on time.monotonic
        self._next = 0
        self.faults = None
        self.dropped = 0
        self.lag = 0.0                           # how far behind the exposures the reader was

    def frame_at(self, t: float):
        """The image exposed around world time ``t`` and its truth (heights in m)."""
        w = self.world
        k = self.true_pixel_size
        bore = w.radius / k
        outer = (w.radius + w.cfg.wall) / k

        def one(ti):
            s = w.state(ti)
            apex = None if s["apex"] is None else self.bath_row - s["apex"] / k
            end = self.bath_row - s["end"] / k
            return s, apex, end

        s, apex, end = one(t)
        subs = [t]
        if apex is not None:
            s0, a0, _ = one(t - self.exposure / 2)
            if a0 is None or abs(a0 - apex) > 0.3:
                subs = [t - self.exposure / 3, t, t + self.exposure / 3]
        bath = self.bath_row if s["bath"] else self.height + 50.0
        imgs = []
        truth = {}
        for ti in subs:
            si, ai, ei = (s, apex, end) if ti == t else one(ti)     # the instant t is solved already
            img, tr = render_tube(self.width, self.height, self.axis, bore, outer, bath, ei, ai,
                                  math.degrees(si["theta"]), noise=0.0)
            imgs.append(img)
            if ti == t:
                truth = tr
        img = np.mean(imgs, axis=0) if len(imgs) > 1 else imgs[0]
        img = img + self.rng.standard_normal(img.shape, dtype=np.float32) * np.float32(0.01 * 180.0)
        truth.update(apex_height=s["apex"], end_height=s["end"], theta_deg=math.degrees(s["theta"]),
                     pixel_size=k, world_time=t)
        return img.astype(np.float32), truth

    def grab(self):
        hits = frame_faults(self.faults, self.name)
        now = _clock.now()
        newest = int(math.floor((now - self.t0 - self.exposure) / self.period))
        if self._next == 0:                  # acquisition starts with the first grab
            self._next = max(newest, 0)
        k = max(self._next, newest - self.depth + 1)
        if "drop" in hits:
            k += 1
        self.dropped += k - self._next
        self.lag = max(now - (self.t0 + k * self.period), 0.0)
        ready = self.t0 + k * self.period + self.exposure
        if ready > now:
            _clock.sleep(ready - now)
        self._next = k + 1
        t_world = k * self.period
        img, truth = self.frame_at(t_world)
        spoil_frame(img, hits, self.rng)
        stamp = self.t0 + t_world + float(self.rng.normal(0.0, self.jitter))
        return _Frame(img, stamp, self.pixel_size, k, {"truth": truth})

    def identity(self) -> dict:
        return {"instrument": self.name, "kind": "simulated high-speed camera (back-lit tube)",
                "width": self.width, "height": self.height, "pixel_size": self.pixel_size,
                "frame_rate": 1.0 / self.period}

    def close(self) -> None:
        pass
