"""Run a ``capillab`` command in the test's own process, as a child would see it.

``run_cli("run", "stream", "--sim", "--json", ...)`` calls ``capillab.daq.cli.main`` (the function
the ``capillab`` entry point calls) and returns ``CliResult(returncode, stdout, stderr)``, the
shape of the suite's former ``subprocess.run([sys.executable, "-m", "capillab.daq.cli", ...])``
helpers. A child interpreter costs about 1.7 s of CPU in start-up and imports (scipy, h5py,
pint, cv2) before the command does anything; in this process those imports are paid once per
test session.

What the command sees, as in a child:

- ``sys.stdout`` and ``sys.stderr`` are fresh text streams (UTF-8, not a terminal, so no
  progress bar is drawn, as with ``capture_output=True``), ``sys.stdin`` is at its end unless
  ``input`` is given. The root logger has no handler when ``main`` calls ``logging.basicConfig``,
  so the ``capillab: ...`` log lines land in the captured stderr (with pytest's own handlers
  there, basicConfig would add nothing and the lines would go to pytest instead); tqdm's
  ``logging_redirect_tqdm`` finds that handler on the captured stream. Warnings are filtered as
  Python's defaults filter them without ``-W``/``PYTHONWARNINGS`` (conftest.cli_env drops the
  variable for the children too) and printed on the captured stderr.
- ``env`` sets (a value of None removes) environment variables for the call; ``cwd`` is its
  working directory.
- ``SystemExit`` (argparse's ``--help``, ``--version``) gives its code: None is 0, a message
  goes to stderr with code 1, as the interpreter does.

What the command changed is put back afterwards: the environment, the working directory, the
logging configuration (handlers, root level, every existing logger's level, ``logging.disable``; a
handler a library bound to the call's captured stderr at its first import, as distributed does, is
moved to write to ``sys.stderr`` as it is at each write), the warnings filters, dask's
configuration when dask is loaded, and the signal handlers. What the command itself must clean up
and a child would hide is checked instead, and the call fails naming it (after putting it back, so
later tests are not hurt): a simulated clock left installed (the bench installs and removes its
own), a signal handler left changed (the engine restores its SIGINT/SIGTERM/SIGUSR1 handlers), a
non-daemon thread left running and an HDF5 file left open. An exception other than SystemExit that
escapes ``main`` propagates with its traceback: ``main`` turns every error into one line, so that
is a bug the test should show whole.

Where a real child stays (the process is what those tests test): kill -9 and crash tests
(tests/test_runfile_crash.py whole, the killed run of tests/test_engine.py, the killed writers of
tests/test_runfile_damaged.py and tests/test_recorder.py), signals on the wall clock (Ctrl-C in
tests/test_pulloff_e2e.py, SIGUSR1 pause/resume in tests/test_engine.py), the Quick start
(tests/test_readme_quick_start.py), the real command line's output (tests/test_cli_output.py),
the served benches (``sim serve``, ptys and sockets), the GUI's (tests/test_gui_*.py; the refusals
before any window run in-process, the window replaced by a failure), dask's
worker processes of ``analyze --jobs 2`` (tests/test_analyst.py), the busy processes of
tests/test_clock.py, the imports of a fresh interpreter (tests/test_catalog.py,
tests/test_catalog_units.py). Whole runs through the entry point's own process are the
pull-off's (the signal and crash tests, the Quick start, tests/test_cli_output.py) and the
stream's (the kill test); every other bench's runs are in-process: the same ``main`` with the
same arguments, and a child's start-up costs the same whatever it runs.
"""
from __future__ import annotations

import contextlib
import copy
import io
import logging
import os
import signal
import sys
import threading
import warnings
from collections.abc import Iterator, Mapping
from typing import NamedTuple

__all__ = ["CliResult", "child_cli", "run_cli"]

#: the handlers a command must leave as it found them (SIGALRM is pytest-timeout's)
_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2, signal.SIGHUP, signal.SIGPIPE,
            signal.SIGALRM, signal.SIGCHLD)


class CliResult(NamedTuple):
    returncode: int
    stdout: str
    stderr: str


class LeakError(AssertionError):
    """The command left process state behind that a child's exit would have hidden."""


def run_cli(*args: str, env: Mapping[str, str | None] | None = None, cwd: str | os.PathLike | None = None,
            input: str = "") -> CliResult:
    """``capillab ARGS...`` in this process: (exit code, stdout, stderr); see the module docstring."""
    from capillab.daq.cli import main

    out, err = _text_stream(), _text_stream()
    leaks: list[str] = []
    with _restored_process(leaks), _environment(env), _working_directory(cwd), _logging_fresh(out, err), \
            _child_warnings(err), _streams(out, err, input):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:
            code = _exit_code(exc, err)
    if leaks:
        raise LeakError(f"capillab {' '.join(map(str, args))} left behind: " + "; ".join(leaks))
    return CliResult(int(code), _text(out), _text(err))


def child_cli(*args: str, env: Mapping[str, str | None] | None = None, cwd: str | os.PathLike | None = None,
              input: str = "", timeout: float = 300) -> CliResult:
    """``python -m capillab.daq.cli ARGS...`` in a real child process, for the tests whose point
    is the process (a whole entry point end to end): the same arguments and result as
    :func:`run_cli`. Without PYTHONWARNINGS, as a user's shell has it."""
    import subprocess

    child_env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    for key, value in (env or {}).items():
        if value is None:
            child_env.pop(key, None)
        else:
            child_env[key] = str(value)
    p = subprocess.run([sys.executable, "-m", "capillab.daq.cli", *map(str, args)], capture_output=True,
                       text=True, input=input, timeout=timeout, env=child_env, cwd=cwd)
    return CliResult(p.returncode, p.stdout, p.stderr)


def _text_stream() -> io.TextIOWrapper:
    return io.TextIOWrapper(io.BytesIO(), encoding="utf-8", newline="", write_through=True)


def _text(stream: io.TextIOWrapper) -> str:
    """What ``subprocess.run(..., text=True)`` reads: universal newlines."""
    stream.flush()
    buffer = stream.buffer
    assert isinstance(buffer, io.BytesIO)
    return buffer.getvalue().decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")


def _exit_code(exc: SystemExit, err: io.TextIOWrapper) -> int:
    if exc.code is None:
        return 0
    if isinstance(exc.code, int):
        return exc.code
    print(exc.code, file=err)          # sys.exit("message"): the interpreter prints it, exit 1
    return 1


@contextlib.contextmanager
def _streams(out: io.TextIOWrapper, err: io.TextIOWrapper, input: str) -> Iterator[None]:
    saved = sys.stdin, sys.stdout, sys.stderr
    sys.stdin, sys.stdout, sys.stderr = io.StringIO(input), out, err
    try:
        yield
    finally:
        sys.stdin, sys.stdout, sys.stderr = saved


@contextlib.contextmanager
def _environment(env: Mapping[str, str | None] | None) -> Iterator[None]:
    saved = dict(os.environ)
    for key, value in (env or {}).items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = str(value)
    try:
        yield
    finally:
        # the whole environment back, also what the command set itself (gui's QT_QPA_PLATFORM)
        os.environ.clear()
        os.environ.update(saved)


@contextlib.contextmanager
def _working_directory(cwd) -> Iterator[None]:
    saved = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        yield
    finally:
        os.chdir(saved)


class _CurrentStream:
    """``sys.stderr`` (or stdout) as it is at each write, for a handler a library made on the
    captured stream when it was first imported inside a call (distributed's logging setup does):
    its lines reach the next call's capture, or pytest's, not a finished call's buffer."""

    def __init__(self, name: str):
        self.name = name

    def write(self, text: str) -> int:
        return getattr(sys, self.name).write(text)

    def flush(self) -> None:
        getattr(sys, self.name).flush()


@contextlib.contextmanager
def _logging_fresh(out: io.TextIOWrapper, err: io.TextIOWrapper) -> Iterator[None]:
    """No root handler during the call (main's basicConfig then writes to the captured stderr);
    afterwards the handlers it added to the root closed, every logger that existed as it was, and
    the handlers of loggers made during the call moved off the call's own streams."""
    root = logging.getLogger()
    manager = logging.Logger.manager
    loggers = {name: lg for name, lg in manager.loggerDict.items() if isinstance(lg, logging.Logger)}
    saved = {name: (lg.level, list(lg.handlers), lg.propagate, lg.disabled) for name, lg in loggers.items()}
    root_saved = root.level, list(root.handlers), manager.disable
    root.handlers[:] = []
    try:
        yield
    finally:
        for handler in root.handlers:
            if handler not in root_saved[1]:
                handler.close()
        root.handlers[:] = root_saved[1]
        root.setLevel(root_saved[0])
        logging.disable(root_saved[2])
        for name, (level, handlers, propagate, disabled) in saved.items():
            lg = loggers[name]
            lg.setLevel(level)
            lg.handlers[:] = handlers
            lg.propagate, lg.disabled = propagate, disabled
        captured = {id(out): "stdout", id(err): "stderr"}
        for name, lg in manager.loggerDict.items():
            if name in saved or not isinstance(lg, logging.Logger):
                continue
            for handler in lg.handlers:
                if isinstance(handler, logging.StreamHandler) and id(handler.stream) in captured:
                    handler.setStream(_CurrentStream(captured[id(handler.stream)]))  # type: ignore[arg-type]


@contextlib.contextmanager
def _child_warnings(err: io.TextIOWrapper) -> Iterator[None]:
    """Python's default filters (no -W, no PYTHONWARNINGS), shown on the captured stderr."""
    def show(message, category, filename, lineno, file=None, line=None):
        err.write(warnings.formatwarning(message, category, filename, lineno, line))

    with warnings.catch_warnings():
        warnings.resetwarnings()
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter("ignore", category)
        warnings.filterwarnings("default", category=DeprecationWarning, module="__main__")
        warnings.showwarning = show
        yield


@contextlib.contextmanager
def _restored_process(leaks: list[str]) -> Iterator[None]:
    """Put back what a command must clean up itself, naming each thing it did not."""
    from capillab import clock

    clocks = list(clock._installed)
    handlers = {s: signal.getsignal(s) for s in _SIGNALS}
    threads = set(threading.enumerate())
    h5_files = _open_hdf5()
    dask_config = _dask_config()
    try:
        yield
    finally:
        if clock._installed != clocks:
            leaks.append(f"the clock stack {clock._installed!r} (was {clocks!r})")
            clock._installed[:] = clocks
        for sig, handler in handlers.items():
            if signal.getsignal(sig) != handler:
                leaks.append(f"the {signal.Signals(sig).name} handler {signal.getsignal(sig)!r}")
                signal.signal(sig, handler)
        running = [t.name for t in threading.enumerate() if t not in threads and not t.daemon and t.is_alive()]
        if running:
            leaks.append(f"non-daemon threads running: {', '.join(running)}")
        opened = _open_hdf5() - h5_files
        if opened:
            leaks.append(f"HDF5 files open: {', '.join(sorted(opened))}")
        if dask_config is not None:
            import dask.config

            dask.config.config.clear()
            dask.config.config.update(dask_config)


def _open_hdf5() -> set[str]:
    if "h5py" not in sys.modules:
        return set()
    import h5py

    names = set()
    for fid in h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE):
        with contextlib.suppress(Exception):
            names.add(fid.name.decode() if isinstance(fid.name, bytes) else str(fid.name))
    return names


def _dask_config() -> dict | None:
    """dask's global configuration, which ``dask.config.set`` outside a ``with`` changes for good."""
    if "dask.config" not in sys.modules:
        return None
    import dask.config

    return copy.deepcopy(dask.config.config)
