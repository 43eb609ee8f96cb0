"""docs/cli.md, the command reference, written from the argument parser itself (a test keeps
the two equal: ``python -m capillab.daq.cli_doc > docs/cli.md`` after changing an option).

Each command has its ``--help`` text and an example on the simulated bench; the examples are
what tests/test_cli_output.py runs to check that the output is readable (no float with more
than six significant digits, no bare-SI quantity, no ``nan``). ``RUN.h5`` in an example stands
for a run file the first example made.
"""
from __future__ import annotations

import argparse
import contextlib
import os

#: command -> example on the simulated bench (None: the command serves or opens a window
#: until stopped; its example is shown, not run by the output test)
EXAMPLES = {
    "run": "capillab run pull-off --sim --set cycles=1 --out runs",
    "protocols": "capillab protocols pull-off",
    "check": "capillab check --sim pull-off",
    "report": "capillab report runs/RUN.h5 --out reports",
    "export": "capillab export runs/RUN.h5 --format csv --out tables",
    "analyze": "capillab analyze runs/RUN.h5 --sample theta_gripper_deg=20",
    "info": "capillab info runs/RUN.h5",
    "runs": "capillab runs runs --results",
    "recover": "capillab recover runs/RUN.h5 --out copy.h5",
    "sim list": "capillab sim list",
    "sim serve": None,
    "model": "capillab model sphere-plane --radius 0.5mm --gap 0:100um:3 --volume 0.05uL --liquid water "
             "--angle-sphere 30",
    "image measure": "capillab image measure bridge.png --reference dry.png --scale 2um",
    "image calibrate": "capillab image calibrate gauge.png --gauge 1mm",
    "gui": None,
    "watch": "capillab watch runs/RUN.h5 --quit-when-done",
    "campaign": "capillab campaign docs/campaigns/example.toml --sim --plan",
    "catalog index": "capillab catalog index runs",
    "catalog query": "capillab catalog query --protocol pull-off --db runs/capillab-catalog.sqlite",
    "catalog find": None,
}
#: what a command without a runnable example does instead
NOT_RUN = {
    "sim serve": "capillab sim serve pull-off > bench.toml &   # serves until Ctrl-C",
    "gui": "capillab gui --sim --protocol pull-off --autostart --quit-when-done --screenshot run.png",
    "catalog find": "capillab catalog find UID --db runs/capillab-catalog.sqlite   # UID from 'capillab info'",
}


def _commands(parser: argparse.ArgumentParser, prefix: str = ""):
    """(name, parser) of every leaf command, in the parser's order."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    if prefix and any(a.option_strings for a in parser._actions if a.dest not in ("help",)):
        yield prefix, parser       # a command with options of its own and sub-commands
    for name, sub in subs[0].choices.items():
        yield from _commands(sub, f"{prefix} {name}".strip())


def render() -> str:
    """The whole of docs/cli.md."""
    from .cli import build_parser

    with _columns(96):
        parser = build_parser()
        out = ["# The command line", "",
               "Written from the argument parser (`python -m capillab.daq.cli_doc > docs/cli.md`; a test keeps",
               "them equal). Every command's help, then an example on the simulated bench. Exit codes: 0 done;",
               "1 the experiment failed or was aborted, or an instrument did not answer; 2 bad usage or",
               "configuration, one line per problem naming its key, before any instrument opens.", "",
               "```text", parser.format_help().rstrip(), "```", ""]
        for name, sub in _commands(parser):
            out += [f"## capillab {name}", "", "```text", sub.format_help().rstrip(), "```", ""]
            example = EXAMPLES.get(name) or NOT_RUN.get(name)
            if example:
                out += ["Example:", "", "```bash", example, "```", ""]
    return "\n".join(out)


@contextlib.contextmanager
def _columns(width: int):
    """argparse wraps to $COLUMNS: a fixed width makes the text the same on every terminal."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


if __name__ == "__main__":
    print(render(), end="")
