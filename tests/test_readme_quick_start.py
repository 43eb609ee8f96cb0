"""The README's Quick start prints what the README says it prints: its first command, run as a
user runs it (a subprocess in a fresh folder), gives the block the README shows, line for line
after the run file's path. The simulated bench runs on its own clock, so the same seed gives
the same numbers on any machine and at any load; a change that moves them must say so there."""
import re
import subprocess
import sys
from pathlib import Path

from conftest import cli_env

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_quick_start_prints_the_readmes_block(tmp_path):
    text = README.read_text()
    block = re.search(r"## Quick start\s+```bash\n(.*?)```", text, re.S).group(1)
    first = [ln for ln in block.splitlines() if ln.strip()][0]
    command = first.split("&&", 1)[1].split()
    assert command[:2] == ["capillab", "run"]
    shown = re.search(r"```\n(cycle .*?)```", text, re.S).group(1).rstrip("\n").splitlines()
    p = subprocess.run([sys.executable, "-m", "capillab.daq.cli", *command[1:]], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300, env=cli_env())
    assert p.returncode == 0, p.stderr[-2000:]
    out = p.stdout.rstrip("\n").splitlines()
    assert out[0].startswith("runs/") and out[0].endswith(".h5")
    assert out[1:] == shown
