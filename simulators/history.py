"""A world's recent past: time-stamped values kept over a bounded span, interpolated at past
instants (for instruments that sample the world after the fact, like a storage buffer or a
buffered input). Only the slice around the requested instants is touched."""
from __future__ import annotations

from bisect import bisect_left, bisect_right

import numpy as np


class History:
    def __init__(self, names: tuple[str, ...], keep: int = 300000):
        self.t: list[float] = []
        self.values = {name: [] for name in names}
        self.keep = keep

    def append(self, t: float, **values: float) -> None:
        self.t.append(t)
        for name, v in values.items():
            self.values[name].append(v)
        if len(self.t) > 2 * self.keep:
            del self.t[:self.keep]
            for col in self.values.values():
                del col[:self.keep]

    def extend(self, times, **columns) -> None:
        """Append a block of samples at once (``times`` increasing, after the last one)."""
        self.t.extend(float(t) for t in times)
        for name, v in columns.items():
            self.values[name].extend(np.asarray(v, dtype=float).tolist())
        if len(self.t) > 2 * self.keep:
            del self.t[:self.keep]
            for col in self.values.values():
                del col[:self.keep]

    def set_last(self, **values: float) -> None:
        """The state changed at the last instant kept (an operator's action): what it holds now."""
        for name, v in values.items():
            if self.values[name]:
                self.values[name][-1] = float(v)

    def at(self, times, name: str) -> np.ndarray:
        times = np.asarray(times, dtype=float)
        if not self.t or times.size == 0:
            return np.zeros_like(times)
        i0 = max(bisect_left(self.t, float(times.min())) - 1, 0)
        i1 = min(bisect_right(self.t, float(times.max())) + 1, len(self.t))
        return np.interp(times, self.t[i0:i1], self.values[name][i0:i1])
