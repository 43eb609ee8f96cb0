"""What the command line prints is readable: docs/cli.md is the parser's own reference, and
every example in it, run on the simulated bench, prints no float with more than six
significant digits, no quantity in bare SI (``5e-11 m^3``, ``0.0002961``) and no ``nan``.

Machine formats (``--json``, ``--csv``, TOML) keep plain SI floats on purpose and are not
among the examples. One pull-off run (one cycle) is shared by every example that reads a run
file (module-scoped), so the whole module costs about one short simulated run.
"""
from __future__ import annotations

import logging
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from capillab.daq import cli, cli_doc

ROOT = Path(__file__).resolve().parents[1]

#: a float in scientific notation, as Python prints a bare SI value
_SCI = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?[eE][-+]?\d+(?![\w.])")
#: a decimal float (not a version number or a date's part)
_FLOAT = re.compile(r"(?<![\w.])[-+]?(\d+\.\d+)(?![\w.])")
#: a bare-SI small quantity: three or more zeros after the point (0.0002961 N is 296.1 uN); a
#: std written to its value's decimals (``1.99999 +- 0.00001 um``) is not one
_TINY = re.compile(r"(?<![\w.])(?<!\+- )[-+]?0\.000\d")
_NAN = re.compile(r"\bnan\b", re.IGNORECASE)
#: a run's uid: hexadecimal groups, not numbers (its "7e85" is no exponent)
_UUID = re.compile(r"\b[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\b", re.IGNORECASE)


def unreadable(text: str) -> list[str]:
    """Every place in ``text`` that breaks the rules, as ``line: what``."""
    bad = []
    for line in text.splitlines():
        line = _UUID.sub("<uid>", line)
        for m in _SCI.finditer(line):
            bad.append(f"{line!r}: {m.group()} in scientific notation")
        for m in _FLOAT.finditer(line):
            digits = m.group(1).replace(".", "").lstrip("0")
            if len(digits) > 6:
                bad.append(f"{line!r}: {m.group()} has {len(digits)} significant digits")
        if _TINY.search(line):
            bad.append(f"{line!r}: a bare-SI quantity")
        if _NAN.search(line):
            bad.append(f"{line!r}: nan")
    return bad


def test_the_scanner_finds_what_it_is_for():
    assert unreadable("gap: [7e-05, 7.999999999999999e-05] m")
    assert unreadable("force -0.0002961 outside")
    assert unreadable("rupture distance nan um")
    assert not unreadable("uid: 2e2e43e3-7e85-43be-af58-6ce928f293c2")
    assert unreadable("at stage 0.005179186 m")
    assert not unreadable("293.19 +- 8.91 uN, capillab 0.1.0, xarray 2026.9.0, uid 34d30e0e-88d8, 5.1795 mm")


def test_docs_cli_md_is_the_parsers_reference():
    assert (ROOT / "docs" / "cli.md").read_text() == cli_doc.render(), \
        "docs/cli.md is stale: python -m capillab.daq.cli_doc > docs/cli.md"


def _doc_examples() -> list[str]:
    text = (ROOT / "docs" / "cli.md").read_text()
    blocks = re.findall(r"Example:\n\n```bash\n(.*?)\n```", text, re.S)
    return [b for b in blocks if b in cli_doc.EXAMPLES.values()]


def test_every_command_has_an_example():
    examples = _doc_examples()
    runnable = [e for e in cli_doc.EXAMPLES.values() if e]
    assert examples == runnable
    assert len(examples) >= 15


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A folder as the examples expect it: docs/ for the campaign, a bridge image with its
    dry reference, a slip-gauge image; the run file comes from the first example."""
    from capillab.analysis.image.io import write_image
    from capillab.simulators import render as synth

    d = tmp_path_factory.mktemp("cli-output")
    (d / "docs").symlink_to(ROOT / "docs")
    scene = synth.Scene()
    write_image(d / "bridge.png", synth.render(scene)[0])
    write_image(d / "dry.png", synth.render(scene, wet=False, rng=np.random.default_rng(3))[0])
    write_image(d / "gauge.png", synth.render_gauge(thickness=500.0)[0])
    return d


def _run(argv: list[str], capsys, caplog) -> tuple[int, str]:
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="capillab"):
        code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out + err + "\n".join(caplog.messages)


@pytest.fixture(scope="module")
def outputs(workdir):
    """{example: (exit code, everything it printed)}, each example run once."""
    return {}


@pytest.mark.parametrize("example", [e for e in cli_doc.EXAMPLES.values() if e])
def test_example_output_is_readable(example, workdir, outputs, capsys, caplog, monkeypatch):
    monkeypatch.chdir(workdir)
    if "RUN.h5" in example and not list((workdir / "runs").glob("*.h5")):
        _run(shlex.split(cli_doc.EXAMPLES["run"])[1:], capsys, caplog)
    run_files = sorted((workdir / "runs").glob("*.h5")) if (workdir / "runs").exists() else []
    argv = [a.replace("runs/RUN.h5", str(run_files[0]) if run_files else "runs/RUN.h5")
            for a in shlex.split(example)[1:]]
    if argv[0] == "watch":      # a window: its own process, offscreen
        r = subprocess.run([sys.executable, "-m", "capillab.daq.cli", *argv], capture_output=True, text=True,
                           timeout=300, env={**__import__("os").environ, "QT_QPA_PLATFORM": "offscreen"})
        code, text = r.returncode, r.stdout + r.stderr
    else:
        code, text = _run(argv, capsys, caplog)
    assert code == 0, text[-2000:]
    assert text.strip(), f"{example} printed nothing"
    bad = unreadable(text)
    assert not bad, "\n".join(bad[:20])
