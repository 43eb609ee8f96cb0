"""Exports any tool reads (issue 28): netCDF4/HDF5 that h5netcdf, netCDF4 and xarray open, CF
style (Conventions, units on every variable, time as "seconds since START"), with results,
sample and events; Parquet with units in the field metadata; events in every format; one tidy
CSV with a metadata header; the run's uid in every export."""
import json

import numpy as np
import pandas as pd
import pytest
from test_nexus_files import make_run

from capillab.analysis import tables
from capillab.analysis.runfile import read_run


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return read_run(make_run(tmp_path_factory.mktemp("exp") / "p.h5"))


@pytest.mark.parametrize("writer", ["h5netcdf", "netcdf4"])
def test_netcdf_is_netcdf4_and_cf(run, tmp_path, writer):
    """Whichever engine writes it (tables.netcdf_writer picks netCDF4 when installed, h5netcdf
    otherwise), the file is the same to both readers."""
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    pytest.importorskip({"netcdf4": "netCDF4"}.get(writer, writer))
    (p,) = tables.export(run, tmp_path, "netcdf", netcdf_engine=writer)
    assert p.read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"          # netCDF4 is HDF5
    engines = ["h5netcdf"]
    try:
        import netCDF4  # noqa: F401
        engines.append("netcdf4")
    except ImportError:
        pass
    for engine in engines:
        with xr.open_dataset(p, engine=engine) as ds:
            assert ds.attrs["Conventions"].startswith("CF-")
            assert ds.attrs["uid"] == run.uid and ds.attrs["protocol"] == "pull-off"
            assert np.issubdtype(ds["time_force"].dtype, np.datetime64)     # CF time decoded
            assert ds["force"].shape == run.streams["force"].value.shape
            assert list(ds["event_kind"].values) == [e.kind for e in run.events]
            assert ds["result_pull_off_force"].values == pytest.approx(run.results["pull_off_force"])
            assert ds["sample_volume"].attrs["units"] == "m^3"
    with xr.open_dataset(p, engine="h5netcdf", decode_times=False) as ds:
        assert ds["time_force"].attrs["units"].startswith("seconds since 20")
        assert ds["event_time"].attrs["units"] == ds["time_force"].attrs["units"]
        assert ds["time_force"].values == pytest.approx(run.streams["force"].time)
        numeric = [n for n in [*ds.data_vars, *ds.coords] if ds[n].dtype.kind in "fiu"]
        assert numeric and all("units" in ds[n].attrs for n in numeric), \
            [n for n in numeric if "units" not in ds[n].attrs]
        assert ds["result_pull_off_force"].attrs["units"] == "N"
        assert ds["result_volume"].attrs["ancillary_variables"] == "result_volume_std"
        assert json.loads(ds.attrs["sample"])["liquid"] == "water"
        assert ds.attrs["sample_liquid"] == "water"
        cf = pytest.importorskip("cf_xarray")
        assert cf and "time_force" in ds.cf.axes["T"] and "event_time" in ds.cf.coordinates["time"]


def test_the_netcdf_writer_is_netcdf4_when_installed():
    pytest.importorskip("netCDF4")
    assert tables.netcdf_writer() == "netcdf4"


def test_parquet_keeps_units_in_the_schema(run, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    files = tables.export(run, tmp_path, "parquet")
    names = {p.name for p in files}
    assert {"p.force.parquet", "p.events.parquet", "p.results.parquet", "p.metadata.json"} <= names
    schema = pq.read_schema(tmp_path / "p.force.parquet")
    assert schema.names == ["time", "force"]
    assert schema.field("force").metadata[b"units"] == b"N"
    assert schema.field("time").metadata[b"units"] == b"s"
    meta = json.loads(schema.metadata[b"capillab"])
    assert meta["uid"] == run.uid and meta["stream"] == "force"
    ev = pq.read_table(tmp_path / "p.events.parquet")
    assert ev.column("kind").to_pylist() == [e.kind for e in run.events]
    assert ev.schema.field("time").metadata[b"units"] == b"s"
    res = pq.read_table(tmp_path / "p.results.parquet")
    assert res.schema.field("pull_off_force").metadata[b"units"] == b"N"
    assert pd.read_parquet(tmp_path / "p.force.parquet")["force"].to_numpy() == pytest.approx(
        run.streams["force"].value)


def test_csv_exports_events_and_the_uid(run, tmp_path):
    files = tables.export(run, tmp_path, "csv")
    ev = pd.read_csv([p for p in files if p.name.endswith(".events.csv")][0])
    assert list(ev.columns) == ["time (s)", "kind", "cycle", "value", "units", "detail"]
    assert list(ev["kind"]) == [e.kind for e in run.events]
    meta = json.loads((tmp_path / "p.metadata.json").read_text())
    assert meta["uid"] == run.uid and meta["events"] == len(run.events)
    assert meta["sample_units"]["volume"] == "m^3"


def test_one_tidy_csv_with_a_metadata_header(run, tmp_path):
    from capillab.daq.cli import main

    assert main(["export", str(run.path), "--format", "tidy-csv", "--out", str(tmp_path)]) == 0
    p = tmp_path / "p.tidy.csv"
    header = [line for line in p.read_text().splitlines() if line.startswith("#")]
    assert f"# uid: {run.uid}" in header and "# protocol: pull-off" in header
    df = pd.read_csv(p, comment="#")
    assert list(df.columns) == ["kind", "name", "time", "value", "units", "cycle", "detail"]
    assert (df["kind"] == "stream").sum() == sum(len(s.time) for s in run.streams.values())
    assert (df["kind"] == "event").sum() == len(run.events)
    po = df[(df["kind"] == "result") & (df["name"] == "pull_off_force")]
    assert list(po["units"]) == ["N", "N"] and list(po["cycle"]) == [0, 1]


def test_units_become_udunits():
    """capillab's units text as the CF conventions' UDUNITS-2 units (cf-units parses them)."""
    cf_units = pytest.importorskip("cf_units")
    cases = {"": "1", "deg": "degree", "fraction of saturation (0-1)": "1", "m/px": "m",
             "N per unit RH": "N", "N s/m": "N s/m", "m^3": "m^3", "deg/s": "degree/s",
             "kg water / kg grains": "1", "s since wetting": "s", "percent": "percent"}
    for text, want in cases.items():
        assert tables.cf_units(text) == want, text
        cf_units.Unit(want)


@pytest.fixture(scope="module")
def nested(run):
    """The pull-off run with results shaped like granular-evaporation's: a nested dict (with a
    None and a dashed key) and lists of records (a budget, failures)."""
    from dataclasses import replace

    results = dict(run.results) | {
        "evaporation": {"rate": 1.7e-8, "rate_std": 2e-10, "critical_time": None,
                        "rate_budget": [{"name": "fit", "type": "A", "value": 1.7e-8, "std": 2e-10,
                                         "sensitivity": 1.0, "contribution": 2e-10, "percent": 100.0}],
                        "laws": {"hoffman-voinov-tanner": {"theta_s": 24.5}}},
        "flags": ["the falling-rate period is not resolved", "2 frames refused"],
        "volume_budget": [[{"name": "pixel size", "contribution": 1e-12}],
                          [{"name": "pixel size", "contribution": 2e-12}]],
        "failures": [{"time": 54900.0, "time_std": 173.2, "angle_before": 65.0},
                     {"time": 61500.0, "time_std": 173.3, "angle_before": 49.7}],
        "rate_budget": [{"name": "balance drift", "type": "B", "std": 1e-10},
                        {"name": "fit", "type": "A", "std": 2e-10}],
        "units": dict(run.results.get("units") or {}) | {"rate": "kg/s", "time": "s since wetting",
                                                         "angle_before": "deg"}}
    return replace(run, results=results)


def test_nested_results_and_lists_of_records_reach_every_format(nested, tmp_path):
    """An analyst exporting a run keeps every result: a nested one under its dotted key (with
    its units, a std's being its value's), each list of records as its own table."""
    files = tables.export(nested, tmp_path / "csv", "csv")
    row = pd.read_csv(tmp_path / "csv" / "p.results.csv").set_index("row").loc["run"]
    assert float(row["evaporation.rate (kg/s)"]) == pytest.approx(1.7e-8)
    assert float(row["evaporation.rate_std (kg/s)"]) == pytest.approx(2e-10)
    assert float(row["evaporation.laws.hoffman-voinov-tanner.theta_s"]) == pytest.approx(24.5)
    failures = pd.read_csv(tmp_path / "csv" / "p.results.failures.csv")
    assert list(failures.columns) == ["item", "time (s since wetting)", "time_std (s since wetting)",
                                      "angle_before (deg)"]
    assert list(failures["time (s since wetting)"]) == [54900.0, 61500.0]
    assert {p.name for p in files} >= {"p.results.failures.csv", "p.results.rate_budget.csv",
                                       "p.results.evaporation.rate_budget.csv", "p.results.volume_budget.csv"}
    assert row["flags"] == "the falling-rate period is not resolved; 2 frames refused"
    nested_budget = pd.read_csv(tmp_path / "csv" / "p.results.evaporation.rate_budget.csv")
    assert "contribution (kg/s)" in nested_budget.columns and "percent (percent)" in nested_budget.columns
    assert "value" in nested_budget.columns                      # each input in its own units
    per_cycle = pd.read_csv(tmp_path / "csv" / "p.results.volume_budget.csv")
    assert list(per_cycle["list_index"]) == [0, 1]

    tidy = tables._tidy(nested)
    budget = tidy[tidy["name"] == "rate_budget.std"]
    assert list(budget["value"]) == [1e-10, 2e-10] and list(budget["cycle"]) == [0, 1]
    assert budget["detail"].iloc[0] == "name=balance drift; type=B"
    assert tidy[tidy["name"] == "evaporation.rate"]["units"].item() == "kg/s"

    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    (p,) = tables.export(nested, tmp_path / "nc", "netcdf")
    with xr.open_dataset(p, decode_times=False) as ds:
        assert float(ds["result_evaporation_rate"]) == pytest.approx(1.7e-8)
        assert ds["result_evaporation_rate"].attrs["ancillary_variables"] == "result_evaporation_rate_std"
        assert "result_evaporation_laws_hoffman_voinov_tanner_theta_s" in ds
        assert ds["result_failures_time"].values.tolist() == [54900.0, 61500.0]
        assert ds["result_failures_time"].attrs["units"] == "s"          # a duration, not a CF time
        assert [str(x) for x in ds["result_rate_budget_name"].values] == ["balance drift", "fit"]
        assert ds["result_evaporation_rate_budget_contribution"].attrs["units"] == "kg/s"
        assert "result_evaporation_rate_budget_value" not in ds        # no one unit for it
        assert ds.attrs["result_flags"] == "the falling-rate period is not resolved; 2 frames refused"

    pytest.importorskip("pyarrow")
    tables.export(nested, tmp_path / "pq", "parquet")
    assert pd.read_parquet(tmp_path / "pq" / "p.results.failures.parquet")["time"].tolist() == [54900.0, 61500.0]
