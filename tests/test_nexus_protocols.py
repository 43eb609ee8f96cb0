"""Every protocol's run file, made on its simulated bench, passes nexusformat's validator with
no error, and silx finds its default plot (issue 28, "Done when")."""
import h5py
import pytest
from conftest import PULL_OFF_FAST
from test_loaded_machine import RUNS
from test_nexus_files import nexus_check

from capillab import protocols

pytestmark = pytest.mark.slow

#: the shortest settings that give each analysis what it needs (tests/test_loaded_machine.py's),
#: two quick pull-off cycles
OVERRIDES = {**dict(RUNS),
             "pull-off": {k: v for k, v in (s.split("=", 1) for s in PULL_OFF_FAST[1::2])} | {"cycles": "2"},
             # the default plot of afm-pull-off is the force against humidity: two humidities
             "afm-pull-off": {**dict(RUNS)["afm-pull-off"], "humidities": "30,60"}}


@pytest.fixture(scope="module")
def run_files(tmp_path_factory):
    from capillab.daq.session import RunRequest, run_session

    out = tmp_path_factory.mktemp("every-protocol")
    files = {}
    for name in protocols.PROTOCOLS:
        outcome = run_session(RunRequest(protocol=name, sim=True, out_dir=str(out / name),
                                         assume_yes=True, overrides=OVERRIDES.get(name, {}), seed=1))
        files[name] = (outcome.run_file, outcome.status, outcome.analysis_error)
    return files


@pytest.mark.parametrize("name", list(protocols.PROTOCOLS))
def test_every_protocol_file_validates(run_files, name):
    path, status, _error = run_files[name]
    warnings, errors, lines = nexus_check(path)
    assert errors == 0, lines
    silx_nxdata = pytest.importorskip("silx.io.nxdata")
    with h5py.File(path, "r") as f:
        e = f["entry"]
        assert {"start_time", "end_time", "sample", "instrument", "entry_identifier_uuid"} <= set(e)
        assert "definition" not in e
        assert len(e["instrument"]) > 1            # name + at least one instrument
        nx = silx_nxdata.get_default(f)
        assert nx is not None and nx.is_valid, name
        spec = protocols.load(name).VIEWS.nexus_plot
        if spec and "analyses" in f and not spec[0].startswith("streams:"):
            assert e["main"].attrs["signal"] == spec[0]
