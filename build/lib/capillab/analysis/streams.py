"""Plain stream statistics: sample counts, rate, gaps and monotonicity of the time base."""
from __future__ import annotations

import numpy as np

from .runfile import Run


def summarize(run: Run) -> dict:
    out = {}
    for name, s in run.streams.items():
        t, v = s.time, s.value
        dt = np.diff(t)
        rate = float(1.0 / np.median(dt)) if len(dt) else float("nan")
        gaps = int(np.sum(dt > 1.5 / rate)) if len(dt) else 0
        out[name] = {"samples": int(len(v)), "rate": rate, "gaps": gaps,
                     "monotonic": bool(np.all(dt > 0)) if len(dt) else True,
                     "mean": float(np.mean(v)) if len(v) else float("nan"),
                     "std": float(np.std(v)) if len(v) else float("nan"),
                     "first_time": float(t[0]) if len(t) else float("nan"),
                     "last_time": float(t[-1]) if len(t) else float("nan")}
    return {"status": run.status, "channels": out,
            "units": {"rate": "Hz", "mean": "V", "std": "V", "first_time": "s", "last_time": "s"}}
