import contextlib
import inspect
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

# cf_units sets LC_NUMERIC to "C" while it loads UDUNITS-2 and then restores what
# locale.getlocale() reports; once Qt has set the locale from LANG=C.UTF-8, Python 3.11 reports
# that as en_US.UTF-8, which a minimal machine lacks, and the import fails. Loaded first, before
# any window, it sees the C locale and restores it.
with contextlib.suppress(ImportError):
    import cf_units  # noqa: F401

# the model memo (analysis/model_cache.py) of this session, shared by the xdist workers (they
# inherit the controller's environment) and the CLI children: a session starts cold, as on a
# fresh machine, and leaves the user's cache alone
if "CAPILLAB_CACHE_DIR" not in os.environ:
    import tempfile

    os.environ["CAPILLAB_CACHE_DIR"] = tempfile.mkdtemp(prefix="capillab-test-cache-")


@pytest.fixture
def simulated_time():
    """A discrete-event clock for the test: the protocols' and fakes' waits cost no wall time
    (tests that drive threads or sockets on the wall clock must not use it)."""
    from capillab import clock

    with clock.using(clock.SimulatedClock()) as sim:
        yield sim


@pytest.fixture
def world():
    from capillab.simulators.world import PullOffWorld

    return PullOffWorld()


def cli_env():
    env = dict(os.environ)
    env.pop("PYTHONWARNINGS", None)
    return env


@pytest.fixture
def transcript():
    """``transcript(steps, name=...)`` -> a ScriptedTransport; at the end of the test every
    scripted exchange must have been used (a transcript test that stops early fails)."""
    from transcript import ScriptedTransport

    return ScriptedTransport


@pytest.fixture(autouse=True)
def _transcripts_used_up():
    """Every ScriptedTransport a test made, directly, in a helper or through ``transcript``,
    must end used up and without a wrong write, even one the driver caught: checked here so
    that no transcript test can forget to check itself."""
    import transcript

    transcript.forget_all()            # transports made at import time belong to no test
    yield
    transcript.verify_all()


# a ten-cycle pull-off with the side camera on the simulated bench, shared by the pull-off
# end-to-end tests (one simulated run, made in this process)
PULL_OFF_FAST = ["--set", "approach_speed=600um/s", "--set", "travel_speed=3mm/s", "--set", "dwell=0.05s",
                 "--set", "retract_distance=0.42mm", "--set", "approach_start=5.3mm",
                 "--set", "max_blind_travel=100um",
                 "--set", "max_sample_gap=1.5s"]   # a loaded 2-core machine stalls the in-process simulators


@pytest.fixture(scope="session")
def pull_off_ten_cycles(tmp_path_factory):
    """(analysis, truth, frames shape, seconds, run file) of ``capillab run pull-off --sim
    --set cycles=10 --set retract_speed=200um/s`` with PULL_OFF_FAST, in this process
    (tests/clirun.py; real pull-off children run in the signal tests and the Quick start's)."""
    import json
    import time

    import h5py
    from clirun import run_cli

    out = tmp_path_factory.mktemp("pull-off-10")
    t0 = time.monotonic()
    code, stdout, stderr = run_cli("run", "pull-off", "--sim", "--json", "--out", str(out), "--set", "cycles=10",
                                   "--set", "retract_speed=200um/s", *PULL_OFF_FAST)
    assert code == 0, stderr
    r = json.loads(stdout)
    with h5py.File(r["run_file"], "r") as f:
        truth = json.loads(f.attrs["simulation_truth"])
        frames = f["images/camera/frames"].shape
    return r["analysis"], truth, frames, time.monotonic() - t0, r["run_file"]


TESTS = Path(__file__).parent


def pytest_collection_modifyitems(config, items):
    """Spread the tests over the xdist workers one by one (``--dist loadgroup``), except those
    sharing a costly fixture: the tests that use a module- or session-scoped fixture of this
    suite go to one worker together, so the fixture is made once (whole files to a worker
    balanced badly: a few files hold most of the suite's CPU)."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        groups = []
        for name in info.names_closure:
            defs = info.name2fixturedefs.get(name) or ()
            for d in defs[-1:]:
                source = inspect.getsourcefile(d.func) if d.scope in ("module", "session") else None
                where = Path(source) if source else None
                if where is not None and TESTS in where.parents:
                    groups.append((d.scope, f"{d.scope}:{where.name}:{name}" if d.scope == "session"
                                   else f"module:{item.module.__name__}"))
        if groups:
            # a session fixture outranks a module's: the broadest sharing decides the worker
            groups.sort(key=lambda g: g[0] != "session")
            item.add_marker(pytest.mark.xdist_group(name=groups[0][1]))
