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
        self.abort_reason = ""

    # --- for protocols --------------------------------------------------------------------
    def role(self, name: str, required: bool = True):
        return self.instruments.role(name, required)

    def clock(self) -> float:
        return self.recorder.clock()

    def record(self, stream: str, t: float, value: float) -> None:
        self.recorder.record(stream, t, value)

    def event(self, kind: str, cycle: int = -1, detail: str = "", t: float | None = None) -> None:
        log.info("%s%s%s", kind, f" (cycle {cycle + 1})" if cycle >= 0 else "", f": {detail}" if detail else "")
        self.recorder.event(kind, t, cycle, detail)

    def checkpoint(self) -> None:
        """Raise RunAborted when an abort was requested; call it often."""
        if self._abort.is_set():
            raise RunAborted(self.abort_reason or "aborted")

    def sleep(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.checkpoint()
            time.sleep(min(left, 0.05))

    def prompt(self, message: str) -> None:
        """An operator step. Simulated benches and --yes answer it at once."""
        self.event("prompt", detail=message)
        if self.simulated or self.assume_yes:
            return
        try:
            input(f"[operator] {message} - press Enter when done ")
        except EOFError:
            raise RunFailed(f"operator step needs an answer but stdin is closed: {message}") from None

    def request_abort(self, reason: str = "aborted by operator") -> None:
        self.abort_reason = reason
        self._abort.set()


def run_protocol(protocol, ctx: RunContext) -> tuple[str, str]:
    """Run ``protocol.run(ctx)``; returns (status, reason). Never raises for run failures."""
    previous = {}

    def on_signal(signum, frame):
        ctx.request_abort(f"aborted by {signal.Signals(signum).name}")

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    status, reason = "completed", ""
    try:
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
