"""The drying-slope bench's side camera: the heap in its tray against a back light (Lambert
2010, fig. 6.40), rendered from the world's face at each frame's instant.

Rendering (rows down, columns across the tray, one column per pixel): the height of the
material above the tray floor, h(x), is the plateau behind the crest, the face at its angle
down to the foot, and the fallen grains spread beyond it (simulators.granular_world); the
surface carries grain-scale roughness (``roughness`` std, correlated over about a grain),
redrawn when a layer falls and fixed in between (the grains do not move while the face
stands). Each column's coverage is exact for its surface row; the tray below the floor is as
dark as the material; then Gaussian blur (1 px) and sensor noise (1 % of the contrast). Before
the heap is shaped the camera sees the empty tray.

Frames are taken on request (``grab``), exposed at the instant of the request, stamped with
it, with the nominal pixel size (the true one is drawn off it; the slope angle does not
depend on it). Faults per ``grab`` as every in-process camera (simulators/faults.py).
"""
from __future__ import annotations

import math

import numpy as np

from capillab import clock as _clock

from .camera_sim import _Frame
from .faults import FaultableInstrument, frame_faults, spoil_frame


class SlopeCamera(FaultableInstrument):
    def __init__(self, world, pixel_size: float, nominal_pixel_size: float, width: int = 360,
                 height: int = 240, floor_row: float = 215.3, name: str = "camera", seed: int = 11,
                 bright: float = 200.0, dark: float = 25.0, blur: float = 1.0, noise: float = 0.01):
        self.world, self.name = world, name
        self.true_pixel_size, self.pixel_size = pixel_size, nominal_pixel_size
        self.width, self.height, self.floor_row = width, height, floor_row
        self.bright, self.dark, self.blur, self.noise = bright, dark, blur, noise
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self._n = 0
        self._cache: dict[int, np.ndarray] = {}
        self.frames = 0

    def heights(self, face: dict | None, count: int) -> np.ndarray:
        """Height of the material above the tray floor per column (px)."""
        if face is None:
            return np.zeros(self.width)
        k = self.true_pixel_size
        x = (np.arange(self.width) + 0.5) * k
        top = face["debris"] + face["height"]
        h = np.where(x <= face["crest"], top, top - (x - face["crest"]) * math.tan(face["angle"]))
        h = np.maximum(h, face["debris"]) / k
        from scipy.ndimage import gaussian_filter1d

        rough = np.random.default_rng([self.seed, count]).standard_normal(self.width)
        rough = gaussian_filter1d(rough, 1.0)
        rough *= self.world.cfg.roughness / k / max(float(np.std(rough)), 1e-12)
        return np.where(h > 0, np.maximum(h + rough, 0.0), 0.0)

    def _clean(self, face, count) -> np.ndarray:
        if count not in self._cache:
            import cv2

            surface = self.floor_row - self.heights(face, count)
            rows = np.arange(self.height, dtype=np.float64)[:, None]
            cover = np.clip(rows + 0.5 - surface[None, :], 0.0, 1.0)
            img = (self.bright - (self.bright - self.dark) * cover).astype(np.float32)
            if self.blur:
                img = cv2.GaussianBlur(img, (0, 0), self.blur)
            self._cache = {count: img}
        return self._cache[count]

    def grab(self):
        hits = frame_faults(self.faults, self.name)
        if "drop" in hits:
            self._n += 1
        t = _clock.now()
        face, count = self.world.face_at(t - self.world.t0)
        key = -1 if face is None else count
        img = self._clean(face, key)
        noisy = img + self.rng.standard_normal(img.shape, dtype=np.float32) * np.float32(
            self.noise * (self.bright - self.dark))
        spoil_frame(noisy, hits, self.rng)
        self._n += 1
        self.frames += 1
        truth = {} if face is None else {"angle_deg": math.degrees(face["angle"]), "failures": count}
        return _Frame(noisy, t, self.pixel_size, self._n - 1, {"truth": truth})

    def identity(self) -> dict:
        return {"instrument": self.name, "kind": "simulated back-lit side camera on a drying slope",
                "width": self.width, "height": self.height, "pixel_size": self.pixel_size}

    def close(self) -> None:
        return None
