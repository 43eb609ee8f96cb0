"""The sample watchdog: while motion is under way, every monitored stream must keep
delivering samples. A gap longer than ``max_sample_gap`` sends an emergency stop to every
stoppable instrument and fails the run (docs/design.md section 8: never move blind).

Its look every ``poll`` seconds is a timer on the run's clock (capillab.clock): on a real
bench a thread of its own (the protocol's thread may be blocked in a read); on the in-process
simulated bench an event on the simulated clock, fired at its own simulated time while the
run's thread waits, so a busy computer cannot make a stream look silent."""
from __future__ import annotations

import threading

from capillab import clock


class SampleWatchdog:
    def __init__(self, max_gap: float, on_trip, poll: float = 0.005):
        self.max_gap = max_gap
        self.on_trip = on_trip
        self.poll = poll
        self._last: dict[str, float] = {}
        self._watched: set[str] = set()
        self._lock = threading.Lock()
        self._timer = None
        self.tripped: str | None = None

    def watch(self, streams, active: bool = True) -> None:
        """Start (or stop) watching ``streams``; watching starts from now."""
        now = clock.now()
        with self._lock:
            for s in streams:
                if active:
                    self._watched.add(s)
                    self._last[s] = now
                else:
                    self._watched.discard(s)
        if active and self._timer is None:
            self._timer = clock.every(self.poll, self._look, name="sample-watchdog")

    def fed(self, stream: str) -> None:
        self._last[stream] = clock.now()

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()

    def _look(self) -> None:
        if self.tripped is not None:
            return
        now = clock.now()
        with self._lock:
            late = [(s, now - self._last[s]) for s in self._watched if now - self._last[s] > self.max_gap]
            if late:
                self._watched.clear()
        if late:
            stream, gap = max(late, key=lambda x: x[1])
            self.tripped = f"no {stream} sample for {gap * 1e3:.0f} ms (max_sample_gap {self.max_gap * 1e3:.0f} ms)"
            self.on_trip(self.tripped)
