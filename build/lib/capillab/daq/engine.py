"""The run engine: a protocol runs against a RunContext that holds the instruments, the
recorder and the run state; the engine owns the run file's life (running -> completed |
aborted | failed), stops all motion on the way out, and turns signals into an abort.
"""
from __future__ import annotations

import logging
import signal
import threading
import time
import traceback

from capillab.drivers.errors import InstrumentError

from .errors import ConfigError, RunAborted, RunFailed
from .interlocks import Interlocks
from .recorder import RunRecorder

log = logging.getLogger("capillab")


class RunContext:
    def __init__(self, instruments, recorder: RunRecorder, settings: dict, sample: dict,
                 simulated: bool = False, assume_yes: bool = False):
        self.instruments = instruments
        self.recorder = recorder
        self.settings = settings
        self.sample = sample
        self.simulated = simulated
        self.assume_yes = assume_yes
        self._abort = threading.Event()
        self._pause = threading.Event()
        self.abort_reason = ""
        self.state = "idle"
        self.protocol = None
        self._progress_t0 = None
        self._in_pause = False
        self.interlocks = Interlocks()
        self.simulator = None          # the simulated bench, which performs operator actions

    # --- for protocols --------------------------------------------------------------------
    def role(self, name: str, required: bool = True):
        return self.instruments.role(name, required)

    def clock(self) -> float:
        return self.recorder.clock()

    def record(self, stream: str, t: float, value: float) -> None:
        self.recorder.record(stream, t, value)
        self._guard(stream, t, value)

    def _guard(self, stream, times, values) -> None:
        trip = self.interlocks.check(stream, times, values)
        if trip is None:
            return
        limit, t_cross, value = trip
        problems = self.instruments.stop_all()
        t_stop = self.clock()
        detail = (f"{stream} {value:.4g} outside {limit.describe()}; crossing sample t={t_cross:.6f} s, "
                  f"stop sent t={t_stop:.6f} s, delay {1e3 * (t_stop - t_cross):.1f} ms")
        self.event("interlock", detail=detail, t=t_stop)
        for p in problems:
            log.warning("while stopping motion: %s", p)
        raise RunFailed(f"interlock: {stream} {value:.4g} outside {limit.describe()}; motion and output "
                        f"stopped {1e3 * (t_stop - t_cross):.1f} ms after the crossing sample")

    def event(self, kind: str, cycle: int = -1, detail: str = "", t: float | None = None) -> None:
        log.info("%s%s%s", kind, f" (cycle {cycle + 1})" if cycle >= 0 else "", f": {detail}" if detail else "")
        self.recorder.event(kind, t, cycle, detail)

    def checkpoint(self) -> None:
        """Where a protocol may be paused or aborted; call it often.

        Abort raises RunAborted. A pending pause takes effect here: the protocol's ``hold``
        stops its actuators where they are, its ``idle`` keeps the sensors recording while
        paused, and its ``resume`` carries on from where it held (no rewind, no replay)."""
        if self._abort.is_set():
            raise RunAborted(self.abort_reason or "aborted")
        if self._pause.is_set() and not self._in_pause:
            self._paused_loop()

    def _paused_loop(self) -> None:
        self._in_pause = True
        try:
            self.state = "paused"
            self.event("pause")
            hold = getattr(self.protocol, "hold", None)
            if hold:
                hold(self)
            idle = getattr(self.protocol, "idle", None)
            while self._pause.is_set() and not self._abort.is_set():
                if idle:
                    idle(self)
                else:
                    time.sleep(0.02)
            if self._abort.is_set():
                raise RunAborted(self.abort_reason or "aborted")
            self.event("resume")
            self.state = "running"
            resume = getattr(self.protocol, "resume", None)
            if resume:
                resume(self)
        finally:
            self._in_pause = False

    def sleep(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.checkpoint()
            time.sleep(min(left, 0.05))

    def run_time(self, t_monotonic: float) -> float:
        """A time.monotonic instant on the run clock."""
        return t_monotonic - self.recorder.t0

    def record_frame(self, camera: str, frame) -> None:
        self.recorder.record_frame(camera, self.run_time(frame.timestamp), frame.image)

    def record_block(self, stream: str, times, values) -> None:
        self.recorder.record_block(stream, times, values)
        self._guard(stream, times, values)

    def progress(self, done: float, total: float, what: str) -> None:
        """Progress with an ETA: a bar on a terminal, a log line per step otherwise."""
        import sys

        now = time.monotonic()
        if self._progress_t0 is None or done == 0:
            self._progress_t0 = now
        elapsed = now - self._progress_t0
        eta = elapsed / done * (total - done) if done > 0 else float("nan")
        eta_text = f"ETA {eta:.0f} s" if eta == eta else "ETA -"
        if sys.stderr.isatty():
            width = 30
            filled = int(width * done / total) if total else width
            sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done:g}/{total:g} {what} {eta_text} ")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        else:
            log.info("progress: %g/%g %s, %s", done, total, what, eta_text)

    def prompt(self, message: str, action: str | None = None, **params) -> None:
        """An operator step. On the simulated bench the world performs ``action`` at once;
        with a person, it waits for Enter (or goes on at once with --yes)."""
        self.event("prompt", detail=message)
        if self.simulator is not None and action:
            self.simulator.act(action, **params)
            return
        if self.simulated or self.assume_yes:
            return
        try:
            input(f"[operator] {message} - press Enter when done ")
        except EOFError:
            raise RunFailed(f"operator step needs an answer but stdin is closed: {message}") from None

    def request_abort(self, reason: str = "aborted by operator") -> None:
        self.abort_reason = reason
        self._abort.set()

    def request_pause(self) -> None:
        self._pause.set()

    def request_resume(self) -> None:
        self._pause.clear()

    def toggle_pause(self) -> None:
        if self._pause.is_set():
            self.request_resume()
        else:
            self.request_pause()

    @property
    def paused(self) -> bool:
        return self.state == "paused"


def run_protocol(protocol, ctx: RunContext) -> tuple[str, str]:
    """Run ``protocol.run(ctx)``; returns (status, reason). Never raises for run failures."""
    previous = {}

    def on_signal(signum, frame):
        ctx.request_abort(f"aborted by {signal.Signals(signum).name}")

    def on_pause_signal(signum, frame):
        ctx.toggle_pause()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
        previous[signal.SIGUSR1] = signal.signal(signal.SIGUSR1, on_pause_signal)
    status, reason = "completed", ""
    ctx.protocol = protocol
    ctx.state = "running"
    try:
        if ctx.interlocks.limits:
            ctx.event("interlocks", detail="; ".join(f"{s} {', '.join(d)}" for s, d in
                                                      ctx.interlocks.describe().items())[:230])
        ctx.event("start", detail=protocol.NAME)
        protocol.run(ctx)
        ctx.event("end")
    except RunAborted as exc:
        status, reason = "aborted", str(exc)
    except RunFailed as exc:
        status, reason = "failed", str(exc)
    except InstrumentError as exc:
        status, reason = "failed", f"instrument error: {exc}"
    except ConfigError as exc:
        status, reason = "failed", f"configuration: {exc}"
    except Exception as exc:  # a bug must still leave a failed, readable run file
        status, reason = "failed", f"internal error: {type(exc).__name__}: {exc}"
        log.debug("%s", traceback.format_exc())
    finally:
        ctx.state = status
        problems = ctx.instruments.stop_all()
        if status != "completed":
            try:
                ctx.event("fault" if status == "failed" else "abort", detail=reason)
            except Exception:
                pass
        for p in problems:
            log.warning("while stopping motion: %s", p)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status, reason
