"""``capillab gui`` (the operator's live window) and ``capillab watch RUN.h5`` (review).

    capillab gui [--bench FILE | --sim] [--protocol NAME] [--set k=v ...] [--config FILE]
                 [--out DIR] [--autostart] [--speed X] [--quit-when-done] [--screenshot FILE.png]
    capillab watch RUN.h5 [--quit-when-done] [--screenshot FILE.png]

Exit codes as ``capillab run``: 0 the run completed and its analysis worked, 1 it failed or
was aborted, 2 bad usage or configuration. Without a display (no ``DISPLAY`` or
``WAYLAND_DISPLAY``) Qt's offscreen platform is used, so headless runs and screenshots work.
"""
from __future__ import annotations

import os
import sys


def _qt_app():
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    if os.environ.get("QT_QPA_PLATFORM") == "offscreen":
        os.environ.setdefault("QT_LOGGING_RULES", "qt.qpa.*=false")
    from PySide6 import QtWidgets

    return QtWidgets.QApplication.instance() or QtWidgets.QApplication(["capillab"])


def _run_window(**kwargs) -> int:
    app = _qt_app()
    from .gui.window import MainWindow

    win = MainWindow(**kwargs)
    win.show()
    code = app.exec()
    if win.exit_code is not None and kwargs.get("quit_when_done"):
        return win.exit_code
    return win.exit_code if win.exit_code is not None else code


def cmd_gui(args) -> int:
    from .errors import ConfigError
    from .session import load_protocol
    from .settings import parse_set_options, resolve_settings

    if args.sim and args.bench:
        raise ConfigError("--sim and --bench: give one (the simulated bench, or a bench file)")
    if not args.sim and not args.bench:
        raise ConfigError("give --bench FILE for real instruments, or --sim for the simulated bench")
    if args.quit_when_done and not args.autostart:
        # nothing would ever be done: the window would wait for a Start that no one presses
        raise ConfigError("--quit-when-done: goes with --autostart (a run that is never started never ends)")
    overrides = parse_set_options(args.set)
    cls = load_protocol(args.protocol)
    resolve_settings(cls.SETTINGS, overrides, complete=False)   # as 'capillab run' checks them
    return _run_window(protocol=args.protocol, bench_file=args.bench, sim=args.sim, overrides=overrides,
                       config_file=args.config, out_dir=args.out, autostart=args.autostart,
                       quit_when_done=args.quit_when_done, screenshot=args.screenshot,
                       speed=_speed(args.speed))


def _speed(text: str) -> float | None:
    """``--speed``: a factor (1 real time, 10 ten times faster) or ``max``."""
    from .errors import ConfigError

    if text.strip().lower() in ("max", "fast", "inf"):
        return None
    try:
        speed = float(text.strip().lower().removeprefix("x"))
    except ValueError:
        raise ConfigError(f"--speed: a factor (1, 10) or max, got {text!r}") from None
    if not speed > 0:
        raise ConfigError(f"--speed: must be positive, got {text!r}")
    return speed


def cmd_watch(args) -> int:
    from capillab.analysis.runfile import RunFileError, read_run

    from .errors import ConfigError

    try:
        read_run(args.run_file)
    except RunFileError as exc:
        raise ConfigError(str(exc)) from None
    return _run_window(review=args.run_file, quit_when_done=args.quit_when_done, screenshot=args.screenshot)


def add_parser(sub) -> None:
    g = sub.add_parser("gui", help="the operator's live window (PySide6 + pyqtgraph)")
    where = g.add_mutually_exclusive_group()
    where.add_argument("--bench", help="bench config (TOML) for real instruments")
    where.add_argument("--sim", action="store_true", help="the simulated bench of the protocol")
    g.add_argument("--protocol", default="pull-off", help="protocol to run (default: pull-off)")
    g.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="fill a setting of the form (repeatable)")
    g.add_argument("--config", help="protocol settings (TOML) to fill the form from")
    g.add_argument("--out", default="runs", help="folder for run files (default: runs)")
    g.add_argument("--autostart", action="store_true", help="start the protocol at once")
    g.add_argument("--speed", default="1", metavar="X",
                   help="with --sim: the simulated bench's pace, 1 (real time, the default), 10, or max "
                        "(as fast as the computer allows); a busy computer makes it fall behind, never trip")
    g.add_argument("--quit-when-done", action="store_true",
                   help="with --autostart: close when the run ends; exit code as 'capillab run'")
    g.add_argument("--screenshot", metavar="FILE.png", help="save the window just before it closes")
    g.set_defaults(func=cmd_gui)

    w = sub.add_parser("watch", help="review a run file (finished or still being written)")
    w.add_argument("run_file")
    w.add_argument("--quit-when-done", action="store_true", help="close once the file is shown")
    w.add_argument("--screenshot", metavar="FILE.png", help="save the window just before it closes")
    w.set_defaults(func=cmd_watch)
