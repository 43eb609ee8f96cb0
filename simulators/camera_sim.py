"""The simulated side camera: renders the world's view as a back-lit image (analysis.image
.synth: exact Young-Laplace meniscus, solids, lens core, blur, uneven light) once per
scene, then adds fresh sensor noise to every frame, so it streams 1024 x 768 frames well
above 30 frames/s; each frame carries the true gap, volume and contact angles. Operator
actions switch the view: ``show_gauge`` (the 1 mm slip gauge), ``dry`` and ``wet``.

Faults (simulators/faults.py; ``set_faults``) act per ``grab``: ``nan`` puts NaN in a 16 x 16
patch (``once``) or the whole frame (``repeat``); ``out-of-range`` saturates it (the patch or
the frame at 9.9e37); ``garble`` replaces a band of rows (16, or all with ``repeat``) by
garbage; ``drop`` loses a frame (the index skips one); ``slow`` / ``delay`` return it late
(50-200 ms / 2 s); ``stall`` waits ``by`` (default 1 s) and raises TimeoutError on every grab;
``close`` raises ConnectionError on every grab."""
from __future__ import annotations

import hashlib

import numpy as np

from capillab import clock as _clock

from . import render as synth
from .faults import FaultableInstrument, frame_faults, spoil_frame

#: the noiseless images already rendered, by everything they are a function of (the scene
#: without its noise, the view, the gauge and the pixel size): a 1024 x 768 scene costs about
#: 0.1 s to render, and a fault matrix builds the same bench dozens of times
_RENDERED: dict[tuple, tuple[np.ndarray, dict]] = {}


def _key(value):
    """A hashable stand-in for a scene field (arrays by their bytes)."""
    if isinstance(value, np.ndarray):
        return ("array", value.shape, value.dtype.str, hashlib.sha1(np.ascontiguousarray(value).tobytes()).hexdigest())
    if isinstance(value, dict):
        return ("dict", tuple(sorted((k, _key(v)) for k, v in value.items())))
    if isinstance(value, (list, tuple)):
        return ("seq", tuple(_key(v) for v in value))
    return value


class _Frame:
    """Same fields as drivers.camera.Frame (a simulator may not import drivers)."""

    def __init__(self, image, timestamp, pixel_size, index, meta):
        self.image, self.timestamp, self.pixel_size, self.index, self.meta = image, timestamp, pixel_size, index, meta


class SimulatedCamera(FaultableInstrument):
    def __init__(self, scene: synth.Scene | None = None, pixel_size: float = 2e-6, gauge: float = 1e-3,
                 name: str = "camera", seed: int = 41):
        self.name = name
        self.scene = scene or synth.Scene()
        self.true_pixel_size = pixel_size
        self.pixel_size = None                 # unknown until calibrated
        self.gauge = gauge
        self.rng = np.random.default_rng(seed)
        self._cache: dict[str, tuple[np.ndarray, dict]] = {}
        self.view = "wet"
        self._n = 0
        self.faults = None

    def _clean(self, view: str):
        if view not in self._cache:
            key = (view, self.gauge, self.true_pixel_size, _key({**self.scene.__dict__, "noise": 0.0}))
            if key not in _RENDERED:
                if len(_RENDERED) >= 8:
                    _RENDERED.pop(next(iter(_RENDERED)))
                _RENDERED[key] = self._render(view)
            self._cache[view] = _RENDERED[key]
        return self._cache[view]

    def _render(self, view: str) -> tuple[np.ndarray, dict]:
        """The noiseless image of ``view`` (read-only: every camera with this scene shares it)
        and its truth."""
        quiet = synth.Scene(**{**self.scene.__dict__, "noise": 0.0})
        if view == "gauge":
            img, truth = synth.render_gauge(quiet.width, quiet.height, self.gauge / self.true_pixel_size,
                                            tilt=0.5, blur=quiet.blur, noise=0.0)
            truth = {"gauge_thickness_px": truth["thickness"], "pixel_size": self.true_pixel_size}
        else:
            img, truth = synth.render(quiet, wet=view == "wet")
            k = self.true_pixel_size
            truth = {"gap": truth["gap"] * k, "pixel_size": k, **(
                {"volume": truth["volume"] * k ** 3, "contact_angle_top": truth["theta_top"],
                 "contact_angle_bottom": truth["theta_bottom"]} if view == "wet" else {})}
        img.setflags(write=False)
        return img, truth

    def grab(self):
        hits = frame_faults(self.faults, self.name)
        if "drop" in hits:
            self._n += 1
        img, truth = self._clean(self.view)
        sigma = self.scene.noise * (self.scene.background - self.scene.dark)
        noisy = img + (self.rng.standard_normal(img.shape, dtype=np.float32) * np.float32(sigma))
        spoil_frame(noisy, hits, self.rng)
        self._n += 1
        return _Frame(noisy, _clock.now(), self.pixel_size, self._n - 1, {"view": self.view, "truth": truth})

    def set_view(self, view: str) -> None:
        if view not in ("wet", "dry", "gauge"):
            raise ValueError(f"unknown camera view {view!r}")
        self.view = view

    def identity(self) -> dict:
        return {"instrument": self.name, "kind": "simulated back-lit side camera",
                "width": self.scene.width, "height": self.scene.height, "pixel_size": self.pixel_size}

    def close(self) -> None:
        pass
