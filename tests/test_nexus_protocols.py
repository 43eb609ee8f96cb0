"""Every protocol's run file, made on its simulated bench, passes nexusformat's validator with
no error, pynxtools' validation runs to the end and finds it valid against the NeXus base
classes (no error, no warning), and silx finds its default plot."""
import functools
import re

import h5py
import numpy as np
import pytest
from shared_runs import shared_run
from short_runs import every_protocol
from test_nexus_files import nexus_check, pynx_check

from capillab import protocols

pytestmark = pytest.mark.slow

#: (seed, settings) of each protocol's run: the shortest that give each analysis what it needs
#: and write every dataset and event kind, shared with other tests (tests/short_runs.py)
PLAN = every_protocol()


class _Runs:
    """Each protocol's run (tests/shared_runs.py), made when a test first asks for it: (run
    file, status, analysis error)."""

    def __init__(self, tmp_path_factory):
        self.factory = tmp_path_factory

    def __getitem__(self, name: str):
        seed, settings = PLAN.get(name, (1, {}))
        run = shared_run(self.factory, name, seed, settings)
        return run.run_file, run.status, run.analysis_error


@functools.cache
def _read(path: str):
    """The run in ``path``, read once for the export and the figure checks (they only read it)."""
    from capillab.analysis.runfile import read_run

    return read_run(path)


@pytest.fixture
def run_files(tmp_path_factory):
    return _Runs(tmp_path_factory)


@pytest.mark.parametrize("name", list(protocols.PROTOCOLS))
def test_every_protocol_completes_on_its_simulated_bench(run_files, name):
    _path, status, error = run_files[name]
    assert (status, error) == ("completed", None), name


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


@pytest.mark.parametrize("name", list(protocols.PROTOCOLS))
def test_every_protocol_file_passes_pynxtools(run_files, name):
    path, _status, _error = run_files[name]
    valid, errors, warnings = pynx_check(path)
    assert errors == [] and warnings == [], (errors, warnings)
    assert valid, name


@pytest.mark.parametrize("name", list(protocols.PROTOCOLS))
def test_every_protocol_exports_cf_netcdf_and_events_everywhere(run_files, name, tmp_path):
    """netCDF4 that xarray opens with both engines, UDUNITS-2 units (cf-units, the CF
    conventions' own units library) on every numeric variable, cf_xarray finds the time axes;
    the events in the netCDF, CSV, Parquet and tidy-CSV exports."""
    import pandas as pd
    import xarray as xr

    from capillab.analysis import tables

    cf_units = pytest.importorskip("cf_units")
    pytest.importorskip("cf_xarray")
    run = _read(run_files[name][0])
    kinds = [e.kind for e in run.events]
    assert kinds, name                                        # every run records its events
    (nc,) = tables.export(run, tmp_path, "netcdf")
    # one read per engine: h5netcdf decodes the CF times as it opens the file, netCDF4's read
    # keeps them raw for the units checks and decodes them after, in memory
    with xr.open_dataset(nc, engine="h5netcdf") as ds:
        assert list(ds["event_kind"].values) == kinds
    with xr.open_dataset(nc, engine="netcdf4", decode_times=False) as ds:
        assert list(ds["event_kind"].values) == kinds
        assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["uid"] == run.uid
        numeric = [n for n in [*ds.data_vars, *ds.coords] if ds[n].dtype.kind in "fiu"]
        bad = []
        for n in numeric:
            try:
                cf_units.Unit(ds[n].attrs["units"])
            except (KeyError, ValueError):
                bad.append((n, ds[n].attrs.get("units")))
        assert numeric and bad == []
        assert {f"time_{s}" for s in run.streams} <= set(ds.cf.axes["T"])
        assert "event_time" in ds.cf.coordinates["time"]
        decoded = xr.decode_cf(ds)
        assert all(np.issubdtype(decoded[f"time_{s}"].dtype, np.datetime64) for s in run.streams), name
    for fmt, events in (("csv", "events.csv"), ("parquet", "events.parquet")):
        files = tables.export(run, tmp_path / fmt, fmt)
        (p,) = [p for p in files if p.name.endswith(events)]
        table = pd.read_csv(p) if fmt == "csv" else pd.read_parquet(p)
        assert list(table["kind"]) == kinds, fmt
    (tidy,) = tables.export(run, tmp_path / "tidy", "tidy-csv")
    df = pd.read_csv(tidy, comment="#")
    assert list(df.loc[df["kind"] == "event", "name"]) == kinds


#: the one protocol whose headline figure has no model curve, and why: "there is no model
#: giving the contact angles" (Lambert 2010, sec. 6.2.3); they are measured for the models
NO_MODEL = {"contact-angle-hysteresis"}
_PM = re.compile(r"\(?(-?\d+(?:\.\d+)?) \+- (\d+(?:\.\d+)?)\)?")


def _significant(text: str) -> int:
    """Significant digits of a printed std: leading zeros never count, an integer's trailing
    zeros neither (they hold the place of digits dropped by the rounding)."""
    digits = text.replace(".", "").lstrip("0")
    return len(digits if "." in text else digits.rstrip("0") or "0")


def test_the_rounding_rule_checker_refuses_what_it_should():
    assert _significant("0.000017") == 2 and _significant("230") == 2 and _significant("0.10") == 2
    assert _significant("0.0001") == 1 and _significant("1.234") == 4


@pytest.mark.parametrize("name", list(protocols.PROTOCOLS))
def test_every_protocol_report_headline_has_the_model_curve_and_error_bars(run_files, name):
    """The figure the report shows first (VIEWS.headline) is drawn from the run the fixture
    made: measured points with error bars (an ErrorbarContainer with finite bars), the model or
    fitted curve (a line of more than two points), integer ticks on count axes, and every
    ``value +- std`` printed on it with the std to two significant digits and the value to the
    same decimal. Rendered at a low dpi: the figure must draw, not look good here."""
    import io

    import matplotlib.pyplot as plt
    from matplotlib.container import ErrorbarContainer
    from matplotlib.ticker import MaxNLocator

    from capillab.analysis.figures import figures_for

    run = _read(run_files[name][0])
    views = protocols.load(name).VIEWS
    figs = figures_for(run, run.results, views.nexus_plot, views.figures, views.model_curve,
                       views.headline)
    assert next(iter(figs)) == views.headline, (name, list(figs))       # the report shows it first
    fig = figs[views.headline]
    fig.savefig(io.BytesIO(), format="png", dpi=30)
    axes = fig.axes
    bars = [c for ax in axes for c in ax.containers if isinstance(c, ErrorbarContainer)
            and (c.has_yerr or c.has_xerr)]
    assert bars, name
    segments = [seg for c in bars for coll in c.lines[2] for seg in coll.get_segments()]
    assert segments and all(np.isfinite(seg).all() for seg in segments), name
    data_lines = {id(c.lines[0]) for c in bars}
    curves = [ln for ax in axes for ln in ax.get_lines()
              if len(ln.get_xdata()) > 2 and id(ln) not in data_lines and ln.get_linestyle() not in ("None", "")]
    if name in NO_MODEL:
        assert curves == [], name
    else:
        assert curves, name
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            label = axis.get_label_text()
            if any(w in label for w in ("cycle", "samples received", "dip", "frames")):
                loc = axis.get_major_locator()
                assert isinstance(loc, MaxNLocator) and loc._integer, (name, label)
    texts = [t.get_text() for ax in axes for t in [ax.title, *ax.texts]
             + (list(ax.get_legend().get_texts()) if ax.get_legend() else [])]
    texts += [t.get_text() for t in fig.texts]
    for value, std in (m.groups() for t in texts for m in _PM.finditer(t)):
        assert _significant(std) == 2, (name, value, std)
        assert len(value.partition(".")[2]) == len(std.partition(".")[2]), (name, value, std)
    plt.close("all")
