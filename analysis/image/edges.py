"""Subpixel edges: threshold crossings along rows and columns, robust line fits."""
from __future__ import annotations

import math

import numpy as np


def crossing(profile: np.ndarray, threshold: float, start: int, step: int) -> float | None:
    """Subpixel index where ``profile`` first crosses ``threshold`` walking from ``start``
    by ``step`` (+1 or -1), by linear interpolation between the two samples around it."""
    seq = profile[start::step] if step > 0 else profile[start::-1]
    if len(seq) < 2:
        return None
    above = seq > threshold
    change = np.nonzero(above[1:] != above[0])[0]
    if not len(change):
        return None
    k = int(change[0])                  # seq[k] on the first side, seq[k + 1] across
    a, b = seq[k], seq[k + 1]
    frac = (threshold - a) / (b - a) if b != a else 0.5
    return start + step * (k + frac)


def column_crossings(img: np.ndarray, cols: np.ndarray, threshold: np.ndarray, from_top: bool):
    """Per column, the first crossing from the top (or bottom) edge of the image,
    vectorised: returns subpixel rows (NaN where none)."""
    sub = img[:, cols].astype(np.float64)
    thr = threshold[None, :]
    if not from_top:
        sub = sub[::-1]
    above = sub > thr
    change = above[1:] != above[:-1]
    idx = np.argmax(change, axis=0)
    has = change[idx, np.arange(len(cols))]
    a = sub[idx, np.arange(len(cols))]
    b = sub[idx + 1, np.arange(len(cols))]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(b != a, (threshold - a) / (b - a), 0.5)
    rows = idx + frac
    if not from_top:
        rows = img.shape[0] - 1 - rows
    return np.where(has, rows, np.nan)


def robust_line(x: np.ndarray, y: np.ndarray, iterations: int = 4, k: float = 3.0):
    """y = a + b x, refitted after rejecting points beyond k sigma (floor 0.2 px).
    Returns (a, b, residual std, points kept)."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    keep = np.ones(len(x), dtype=bool)
    a = b = sd = math.nan
    for _ in range(iterations):
        if keep.sum() < 3:
            break
        b, a = np.polyfit(x[keep], y[keep], 1)
        res = y - (a + b * x)
        sd = float(np.std(res[keep]))
        new = np.abs(res) <= max(k * sd, 0.2)
        if np.array_equal(new, keep):
            break
        keep = new
    return float(a), float(b), sd, int(keep.sum())


def edge_width(profile: np.ndarray, lo: float, hi: float, start: int, step: int) -> float | None:
    """Distance between the 25 % and 75 % crossings of a blurred step (= 1.349 sigma)."""
    q1 = crossing(profile, lo + 0.25 * (hi - lo), start, step)
    q3 = crossing(profile, lo + 0.75 * (hi - lo), start, step)
    if q1 is None or q3 is None:
        return None
    return abs(q3 - q1)
