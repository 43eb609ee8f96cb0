"""The run engine: a protocol runs against a RunContext that holds the instruments, the
recorder and the run state; the engine owns the run file's life (running -> completed |
aborted | failed), stops everything that is Stoppable on the way out and records each stop,
and turns signals into an abort.

Never move blind (docs/design.md section 8): a NaN, infinite or unparseable sample is a fault; while
a protocol moves, the sample watchdog trips when a monitored stream falls silent.
"""
from __future__ import annotations

import collections
import contextlib
import logging
import math
import signal
import threading
import traceback

import numpy as np

from capillab import clock
from capillab.analysis.events import EventKind, RunStatus
from capillab.drivers.errors import ConnectionFailed, InstrumentError, InstrumentTimeout
from capillab.drivers.interfaces import EmergencyStoppable

from .errors import ConfigError, RunAborted, RunFailed
from .instruments import SupplyValves
from .interlocks import Interlocks
from .operator import AutoOperator, Operator
from .progress import plan_eta
from .quantity_text import readable
from .recorder import RunRecorder
from .watchdog import SampleWatchdog

log = logging.getLogger("capillab")


class RunContext:
    def __init__(self, instruments, recorder: RunRecorder, settings: dict, sample: dict,
                 operator: Operator | None = None, simulated: bool = False,
                 max_sample_gap: float = 0.1):
        self.instruments = instruments
        self.recorder = recorder
        self.settings = settings
        self.sample = sample
        self.simulated = simulated
        self.operator = operator or AutoOperator()
        self._abort = threading.Event()
        self._pause = threading.Event()
        self.abort_reason = ""
        self.fail_reason = ""
        self.state = "idle"
        self.protocol = None
        self._progress_t0 = None
        self._plan = None
        self._in_pause = False
        self.interlocks = Interlocks()
        self.tolerant: dict[str, int] = {}      # stream -> invalid samples in a row allowed
        self._invalid_run: dict[str, int] = {}
        self.watchdog = SampleWatchdog(max_sample_gap, self._watchdog_trip)
        self.listeners: list = []                # callables(kind, payload) for live views
        self._reading: tuple[str, float] | None = None      # (role, since) of the read in progress
        self._readings: collections.deque = collections.deque(maxlen=16)   # (role, start, end)
        self._bar = None

    # --- for protocols --------------------------------------------------------------------
    def role(self, name: str, capability: type | None = None, required: bool = True):
        return self.instruments.role(name, capability, required)

    def clock(self) -> float:
        return self.recorder.clock()

    def record(self, stream: str, t: float, value: float) -> None:
        self.recorder.record(stream, t, value)
        self._check_valid(stream, t, np.atleast_1d(float(value)))
        self._guard(stream, t, value)
        self.watchdog.fed(stream)

    def record_block(self, stream: str, times, values) -> None:
        self.recorder.record_block(stream, times, values)
        self._check_valid(stream, np.atleast_1d(times), np.asarray(values, dtype=float))
        self._guard(stream, times, values)
        self.watchdog.fed(stream)

    def record_frame(self, camera: str, frame) -> None:
        t = self.run_time(frame.timestamp)
        self.recorder.record_frame(camera, t, frame.image)
        img = frame.image
        if not np.isfinite(img).all():
            self.trip(f"invalid frame: {camera} has non-finite pixels at t={t:.6f} s", t_cross=t)
        if img.size and (img.min() < 0 or img.max() >= self.recorder.IMAGE_LIMIT):
            self.trip(f"invalid frame: {camera} has grey levels outside 0..{self.recorder.IMAGE_LIMIT:g} "
                      f"at t={t:.6f} s", t_cross=t)

    def _check_valid(self, stream, times, values) -> None:
        bad = ~np.isfinite(values)
        if not bad.any():
            self._invalid_run[stream] = 0
            return
        allowed = self.tolerant.get(stream, 0)
        t = np.atleast_1d(times)
        run = self._invalid_run.get(stream, 0)
        for i in np.flatnonzero(bad) if allowed else [int(np.argmax(bad))]:
            run += 1
            ti = float(t[min(i, len(t) - 1)])
            if run > allowed:
                self.trip(f"invalid sample: {stream}{self._source(stream)} is {values[i]} at t={ti:.6f} s"
                          + (f" ({run} in a row, {allowed} tolerated)" if allowed else ""), t_cross=ti)
            self.event(EventKind.INVALID_SAMPLE, detail=f"{stream} {values[i]}", t=ti)
        self._invalid_run[stream] = run if bad[-1] else 0

    def stream_units(self) -> dict[str, str]:
        """stream -> SI unit, from the protocol's streams."""
        return self.protocol.streams() if self.protocol is not None else {}

    def _source(self, stream: str) -> str:
        role = (self.protocol.SOURCES if self.protocol is not None else {}).get(stream)
        return f" from {self.instruments.describe(role)}" if role else ""

    def _guard(self, stream, times, values) -> None:
        hit = self.interlocks.check(stream, times, values)
        if hit is None:
            return
        limit, t_cross, value = hit
        unit = self.stream_units().get(stream, "")
        self.trip(f"interlock: {stream}{self._source(stream)} {value:.4g} {unit} outside {limit.describe(unit)}",
                  t_cross=t_cross,
                  value=value)

    def trip(self, why: str, t_cross: float | None = None, value: float = math.nan) -> None:
        """Stop all motion and output at once, record it, fail the run."""
        results = self.instruments.stop_all()
        t_stop = self.clock()
        delay = "" if t_cross is None else (f"; crossing sample t={t_cross:.6f} s, stop sent "
                                            f"t={t_stop:.6f} s, delay {1e3 * (t_stop - t_cross):.1f} ms")
        kind = EventKind.INTERLOCK if why.startswith("interlock") else EventKind.FAULT
        self.event(kind, detail=(why + delay)[:230], t=t_stop, value=value)
        self._record_stops(results)
        contained, unconfirmed = stop_report(results, _supply_valves(self.instruments))
        tail = "".join(f"; {c}" for c in contained) + (
            f"; stop NOT confirmed by {', '.join(r.instrument for r in unconfirmed)}" if unconfirmed else "")
        after = "" if t_cross is None else f" {1e3 * (t_stop - t_cross):.1f} ms after the crossing sample"
        raise RunFailed(f"{why}; motion and output stopped{after}{tail}")

    def _record_stops(self, results) -> None:
        for r in results:
            if r.ok:
                self.event(EventKind.STOP, detail=f"{r.instrument} ({r.driver}) stopped")
            else:
                self.event(EventKind.STOP_FAILED, detail=f"{r.instrument} ({r.driver}): {r.detail}"[:230])

    @contextlib.contextmanager
    def reading(self, role: str):
        """The protocol is waiting on ``role``'s instrument: a watchdog trip names the reading
        that held the loop longest (a timed-out and retried query, say), not merely the one in
        progress when the gap crossed the limit."""
        start = clock.now()
        self._reading = (role, start)
        try:
            yield
        finally:
            self._reading = None
            self._readings.append((role, start, clock.now()))

    def _longest_reading(self, since: float):
        """The role whose reading covered most of the span from ``since`` to now."""
        now = clock.now()
        spans = list(self._readings) + ([(*self._reading, now)] if self._reading else [])
        best, longest = None, 0.0
        for role, t0, t1 in spans:
            covered = min(t1, now) - max(t0, since)
            if covered > longest:
                best, longest = role, covered
        return best, longest

    def _watchdog_trip(self, why: str) -> None:
        """From the watchdog (its thread, or its timer on the simulated clock): emergency stops
        that need no reply, then fail."""
        role, held = self._longest_reading(clock.now() - self.watchdog.max_gap)
        where = (f" while reading {self.instruments.describe(role)} ({held * 1e3:.0f} ms in that read)"
                 if role else "")
        self.fail_reason = f"sample watchdog: {why}{where}"
        try:
            self.event(EventKind.FAULT, detail=self.fail_reason[:230])
        except Exception as exc:   # the stops below matter more than the record
            log.warning("cannot record the watchdog trip: %s", exc)
        for name, inst in self.instruments.stoppable():
            if isinstance(inst, EmergencyStoppable):
                try:
                    inst.emergency_stop()
                except Exception as exc:   # the other instruments must still be stopped
                    log.warning("emergency stop of %s: %s", name, exc)
        self._abort.set()

    @contextlib.contextmanager
    def motion(self, *streams: str):
        """Motion is under way: the watchdog guards ``streams`` until the block ends."""
        self.watchdog.watch(streams, True)
        try:
            yield
        finally:
            self.watchdog.watch(streams, False)

    def event(self, kind: EventKind, cycle: int = -1, detail: str = "", t: float | None = None,
              value: float = math.nan, units: str = "") -> None:
        """Record an event of ``kind``, which must be an EventKind: a bare string would put a
        kind in the file that no reader and no document knows (TypeError)."""
        if not isinstance(kind, EventKind):
            raise TypeError(f"ctx.event takes an EventKind (analysis/events.py), not "
                            f"{type(kind).__name__} {kind!r}")
        name = kind.value
        log.info("%s%s%s", name, f" (cycle {cycle + 1})" if cycle >= 0 else "",
                 f": {readable(detail)}" if detail else "")
        self.recorder.event(name, t, cycle, detail, value=value, units=units)
        for listener in self.listeners:
            listener("event", {"kind": name, "cycle": cycle, "detail": detail})

    def checkpoint(self) -> None:
        """Where a protocol may be paused or aborted; call it often.

        Abort raises RunAborted. A pending pause takes effect here: the protocol's ``hold``
        stops its actuators where they are, its ``idle`` keeps the sensors recording while
        paused, and its ``resume`` carries on from where it held (no rewind, no replay)."""
        self.ensure_live()
        if self._pause.is_set() and not self._in_pause:
            self._paused_loop()

    def ensure_live(self) -> None:
        """Raise as ``checkpoint`` does after a trip or an abort, without taking a pending pause:
        for code about to command motion, which must not follow a trip the watchdog made while
        the protocol was blocked in a read."""
        if self.fail_reason:
            raise RunFailed(self.fail_reason)
        if self._abort.is_set():
            raise RunAborted(self.abort_reason or "aborted")

    def _paused_loop(self) -> None:
        protocol = self.protocol
        if protocol is None:      # checkpoints come from a running protocol; none: nothing to hold
            return
        self._in_pause = True
        try:
            self.state = "paused"
            self.event(EventKind.PAUSE)
            protocol.hold(self)
            # a pause waits on a person: the simulated clock keeps the wall clock's pace meanwhile
            with clock.paced(1.0):
                while self._pause.is_set() and not self._abort.is_set():
                    protocol.idle(self)
            if self._abort.is_set():
                raise RunAborted(self.abort_reason or "aborted")
            self.event(EventKind.RESUME)
            self.state = "running"
            protocol.resume(self)
        finally:
            self._in_pause = False

    def sleep(self, seconds: float) -> None:
        end = clock.now() + seconds
        while (left := end - clock.now()) > 0:
            self.checkpoint()
            clock.sleep(min(left, 0.05))

    def run_time(self, t_monotonic: float) -> float:
        """An instant on capillab.clock as a time on the run clock (s since the run began)."""
        return t_monotonic - self.recorder.t0

    def progress(self, done: float, total: float, what: str) -> None:
        """Progress of the protocol's own plan: a tqdm bar on a terminal (log lines go above it,
        see ``capillab run``), a log line otherwise, and every live view. The time left comes
        from the protocol's ``plan()`` (daq/progress.py), not from the pace of the first step."""
        import sys

        now = clock.now()
        if self._progress_t0 is None:
            plan = self.protocol.plan() if self.protocol is not None else None
            self._plan = plan if plan and len(plan) == int(total) else None
            self._progress_t0 = now
        eta = plan_eta(self._plan, done, now - self._progress_t0)
        for listener in self.listeners:
            listener("progress", {"done": done, "total": total, "what": what, "eta": eta})
        left = "" if eta is None else f", about {eta:.0f} s left"
        if not sys.stderr.isatty():
            log.info("progress: %g/%g %s%s", done, total, what, left)
            return
        from tqdm import tqdm

        if self._bar is None or self._bar.desc != what or self._bar.total != total:
            if self._bar is not None:
                self._bar.close()
            self._bar = tqdm(total=total, desc=what, leave=True, dynamic_ncols=True,
                             bar_format="{desc}: {n:g}/{total:g} |{bar}| {elapsed}{postfix}")
        self._bar.n = done
        self._bar.set_postfix_str(left.lstrip(", "), refresh=False)
        self._bar.refresh()
        if done >= total:
            self._bar.close()
            self._bar = None

    def prompt(self, message: str, action: str | None = None, **params) -> None:
        """An operator step: recorded, then performed by the operator (a person, nobody with
        --yes, or the simulated world)."""
        self.event(EventKind.PROMPT, detail=message)
        self.operator.perform(message, action, params)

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


def stop_everything(instruments, lost: str | None, note=None) -> list:
    """Every Stoppable stopped in order (``stop_all``), then the Stoppable instrument whose
    link the run lost and every one whose stop was not confirmed reopened and stopped again
    (``reconnect_and_stop``; what is built on each re-stopped through it). A stop whose
    confirmation was cut, duplicated or stalled says nothing of the instrument's state, and
    a fresh link usually confirms it: reported "may still be moving or outputting" otherwise,
    for a generator or a flow controller that had stopped long before."""
    results = instruments.stop_all()
    # a lost instrument with nothing to stop (a hygrometer, a displacement sensor) is not
    # reopened: it cannot be moving or outputting, and a failed reopen would say it may be
    stopped = {r.instrument for r in results}
    again_for = ([lost] if lost in stopped else []) + [
        r.instrument for r in results if not r.ok and r.instrument != lost]
    redone: set[str] = set()
    for name in again_for:
        if name in redone:       # already re-stopped as built on one reopened before it
            continue
        again = instruments.reconnect_and_stop(name, note)
        redone |= {r.instrument for r in again}
        results = [r for r in results if r.instrument not in {a.instrument for a in again}] + again
    return results


def stop_report(results, valves: dict[str, str]) -> tuple[list[str], list]:
    """The unconfirmed stops, split: (one line for each whose supply valve closed, confirmed:
    that output cannot flow whatever its controller holds; the StopResults of those that may
    still be moving or outputting). A flow controller on a dead serial line keeps its last
    setpoint, and nothing reaches it; a normally-closed valve upstream, closed and read back
    closed, shuts its gas all the same. Its valve unconfirmed too, it may still output."""
    closed = {r.instrument for r in results if r.ok}
    contained, unconfirmed = [], []
    for r in results:
        if r.ok:
            continue
        valve = valves.get(r.instrument)
        if valve is not None and valve in closed:
            why = "its link is lost" if r.detail.startswith("link lost") else "its stop is not confirmed"
            contained.append(f"{r.instrument}: {why} ({r.detail}); its supply valve {valve} closed (confirmed)")
        else:
            unconfirmed.append(r)
    return contained, unconfirmed


def _supply_valves(instruments) -> dict[str, str]:
    return instruments.supply_valves() if isinstance(instruments, SupplyValves) else {}


def _stop_reason(reason: str, contained: list[str], unconfirmed: list) -> str:
    """The run's reason with the stops that were not confirmed after it: the root cause first."""
    parts = ([reason] if reason else []) + contained
    if unconfirmed:
        parts.append("stop not confirmed: " + ", ".join(f"{r.instrument} ({r.detail})" for r in unconfirmed)
                     + " may still be moving or outputting")
    return "; ".join(parts)


def _lost_link(exc: Exception) -> str | None:
    if isinstance(exc, (ConnectionFailed, InstrumentTimeout)):
        return exc.instrument
    return None


class DriverWarnings(logging.Handler):
    """During a run, the drivers' warnings (logger ``capillab.drivers``: a read-only query
    asked once more after a timeout, say) become ``driver-warning`` events, so a fault a
    driver recovered from is in the run file, not only on stderr."""

    def __init__(self, ctx: RunContext):
        super().__init__(logging.WARNING)
        self.ctx = ctx

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.ctx.event(EventKind.DRIVER_WARNING, detail=record.getMessage()[:230])
        except Exception as exc:   # a warning must never break the run it reports on
            log.debug("driver warning not recorded: %s", exc)


def _note_as_event(ctx: RunContext):
    """The instruments layer names its reconnect attempts by value (``note("reconnect", ...)``):
    made an EventKind here, so a kind no document lists fails loudly instead of reaching the file."""
    return lambda kind, **kw: ctx.event(EventKind(str(kind)), **kw)


def run_protocol(protocol, ctx: RunContext) -> tuple[RunStatus, str]:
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
    status, reason = RunStatus.COMPLETED, ""
    lost = None
    ctx.protocol = protocol
    ctx.state = RunStatus.RUNNING
    warnings = DriverWarnings(ctx)
    logging.getLogger("capillab.drivers").addHandler(warnings)
    def record_interlocks():
        # the whole set each time a limit is added (the protocol adds its own as it starts):
        # the file's last interlocks event is what guarded the run
        ctx.event(EventKind.INTERLOCKS, detail="; ".join(
            f"{s} {', '.join(d)}" for s, d in ctx.interlocks.describe(ctx.stream_units()).items())[:230])

    try:
        if ctx.interlocks.limits:
            record_interlocks()
        ctx.interlocks.on_change = record_interlocks
        ctx.event(EventKind.START, detail=protocol.NAME)
        protocol.run(ctx)
        # a stale reply left on a link the run no longer queried is a fault like any other
        ctx.instruments.check_quiet()
        ctx.event(EventKind.END)
    except RunAborted as exc:
        status, reason = RunStatus.ABORTED, str(exc)
    except RunFailed as exc:
        status, reason = RunStatus.FAILED, str(exc)
    except InstrumentError as exc:
        status, reason = RunStatus.FAILED, f"instrument error: {exc}"
        lost = _lost_link(exc)
    except ConfigError as exc:
        status, reason = RunStatus.FAILED, f"configuration: {exc}"
    except OSError as exc:     # TimeoutError, ConnectionError: a link or device lost
        status, reason = RunStatus.FAILED, f"link error: {type(exc).__name__}: {exc}"
    except Exception as exc:  # a bug must still leave a failed, readable run file
        status, reason = RunStatus.FAILED, f"internal error: {type(exc).__name__}: {exc}"
        log.debug("%s", traceback.format_exc())
    finally:
        ctx.interlocks.on_change = None
        logging.getLogger("capillab.drivers").removeHandler(warnings)
        ctx.watchdog.close()
        if ctx.fail_reason:       # a trip after the protocol's last checkpoint still fails the run
            later = "" if not reason or ctx.fail_reason in reason else f" (then: {reason})"
            status, reason = RunStatus.FAILED, ctx.fail_reason + later
        ctx.state = status
        if status != RunStatus.COMPLETED:
            try:     # the fault first, with the time it was noticed; then the stops
                ctx.event(EventKind.FAULT if status == RunStatus.FAILED else EventKind.ABORT, detail=reason[:230])
            except Exception as exc:   # the file may be what failed; the stops still go out
                log.warning("cannot record the fault: %s", exc)
        results = stop_everything(ctx.instruments, lost, _note_as_event(ctx))
        try:
            ctx._record_stops(results)
        except Exception as exc:   # the file may be what failed; the stops were still sent
            log.warning("cannot record the stops: %s", exc)
        contained, unconfirmed = stop_report(results, _supply_valves(ctx.instruments))
        if contained or unconfirmed:
            status = RunStatus.FAILED
            reason = _stop_reason(reason, contained, unconfirmed)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status, reason
