"""Reports (issue 28): a protocol with no figure of its own gets its headline relation (its
VIEWS.nexus_plot) with error bars and the model curve; the PDF carries the HTML's tables."""
import re

import h5py
import numpy as np

from capillab.daq.recorder import RunRecorder, write_results
from capillab.daq.report import write_report

RESULTS = {"humidity": [0.5, 0.67, 0.84], "pull_off_force": [1.81e-7, 1.87e-7, 1.9e-7],
           "pull_off_force_std": [2e-9, 2e-9, 3e-9], "model_pull_off_force": [1.76e-7, 1.81e-7, 1.84e-7],
           "slope": 2.4e-8, "slope_std": 2e-9, "status": "completed",
           "units": {"humidity": "1", "pull_off_force": "N", "pull_off_force_std": "N",
                     "model_pull_off_force": "N", "slope": "N per unit RH"}}


def test_afm_report_has_force_against_humidity_and_pdf_tables(tmp_path):
    path = tmp_path / "afm.h5"
    rec = RunRecorder(path, "afm-pull-off", {"sample": {"liquid": "water"}}, {"deflection": "m"})
    rec.record_block("deflection", np.arange(10.0), np.zeros(10))
    rec.close("completed")
    with h5py.File(path, "r+") as f:
        write_results(f, RESULTS)
    page = write_report(path, tmp_path / "rep").read_text()
    assert "alt='headline'" in page
    assert (tmp_path / "rep" / "afm.headline.svg").exists()
    svg = (tmp_path / "rep" / "afm.headline.svg").read_text()
    assert "pull_off_force" in svg and "humidity" in svg
    pdf = write_report(path, tmp_path / "rep", "pdf").read_bytes()
    pages = len(re.findall(rb"/Type\s*/Page\b", pdf))
    assert pages >= 2 + 4                 # streams and headline figures, then four tables


def test_values_print_with_the_std_to_two_digits_and_the_value_to_the_same_decimal():
    from capillab.daq.quantity_text import format_value

    assert format_value(0.04658, "N s/m", 1.7e-5) == "0.046580 +- 0.000017 N s/m"
    assert format_value(2.935e-4, "N", 9.19e-7) == "293.50 +- 0.92 uN"
    assert format_value(6.08e-13, "N/m", 1.2e-14) == "(6.08 +- 0.12)e-13 N/m"
    assert format_value(12345.6, "Hz", 23.0) == "12.346 +- 0.023 kHz"


class _Tables:
    """The HTML page's tables as lists of rows of cell texts (html.parser, the standard library)."""

    def __init__(self, page: str):
        from html.parser import HTMLParser

        tables: list[list[list[str]]] = []

        class P(HTMLParser):
            cell = None

            def handle_starttag(self, tag, attrs):
                if tag == "table":
                    tables.append([])
                elif tag == "tr":
                    tables[-1].append([])
                elif tag in ("td", "th"):
                    self.cell = ""

            def handle_endtag(self, tag):
                if tag in ("td", "th"):
                    tables[-1][-1].append(self.cell)
                    self.cell = None

            def handle_data(self, data):
                if self.cell is not None:
                    self.cell += data

        P().feed(page)
        self.tables = tables


def test_the_pdf_carries_every_table_of_the_html_row_for_row(tmp_path, monkeypatch):
    """The same tables, the same rows, in the same order: the PDF's table pages are fed the
    rows the HTML page shows (every cell whole: a long one wraps over lines, never cut)."""
    from capillab.daq import report

    path = tmp_path / "afm.h5"
    rec = RunRecorder(path, "afm-pull-off", {"sample": {"liquid": "water", "note": "x" * 300}},
                      {"deflection": "m"})
    rec.record_block("deflection", np.arange(10.0), np.zeros(10))
    rec.close("completed")
    with h5py.File(path, "r+") as f:
        write_results(f, RESULTS)
    html_tables = _Tables(write_report(path, tmp_path / "rep").read_text()).tables
    fed = []
    real = report._table_pages

    def spy(title, rows, head):
        fed.append((title.split(": ", 1)[1], [list(map(str, r)) for r in rows]))
        yield from real(title, rows, head)

    monkeypatch.setattr(report, "_table_pages", spy)
    write_report(path, tmp_path / "rep", "pdf")
    titles = [t for t, _ in fed]
    assert titles == ["Run", "Results", "Uncertainty budgets", "Settings", "Sample", "Instruments", "Events"]
    # the HTML's tables: run, results, (budgets as sections), settings, sample, instruments, events
    plain = [t for t in html_tables if t and len(t[0]) != len(report.BUDGET_HEAD)]
    for (title, rows), table in zip([f for f in fed if f[0] != "Uncertainty budgets"], plain):
        assert table[1:] == rows, title
    assert any("x" * 300 in c for _, rows in fed for r in rows for c in r)


def test_the_results_table_shows_nested_results_and_each_record():
    """granular-evaporation keeps its drying curve under ``evaporation`` and its failures as
    records: the report's results table shows both (it showed only grain_mass and frames)."""
    from capillab.daq.report import _result_rows

    result = {"grain_mass": 0.2, "evaporation": {"rate": 1.888e-8, "rate_std": 2.0e-10,
                                                 "laws": {"curve": [1.0, 2.0]}},
              "failures": [{"time": 60600.0, "time_std": 346.0, "angle_before": 64.98}],
              "rate_budget": [{"name": "fit", "std": 1.0}],
              "flags": ["the falling-rate period is not resolved", "2 frames refused"],
              "units": {"grain_mass": "kg", "rate": "kg/s", "time": "s", "angle_before": "deg"}}
    rows = dict(_result_rows(result))
    assert rows["flags"] == "the falling-rate period is not resolved; 2 frames refused"
    assert rows["evaporation.rate"] == "18.88 +- 0.20 ug/s"
    assert rows["failures[1]"] == "time = 16.833 +- 0.096 h; angle_before = 64.98 deg"
    assert "evaporation.laws.curve" not in rows and "rate_budget" not in rows
    # pull-off keeps each cycle's std beside the list under _cycle_std (its _std is the scatter)
    rows = dict(_result_rows({"pull_off_force": [2.93e-4, 2.96e-4], "pull_off_force_std": 2.1e-6,
                              "pull_off_force_cycle_std": [9.0e-6, 9.1e-6], "units": {"pull_off_force": "N"}}))
    assert rows["pull_off_force"] == "293.0 +- 9.0 uN, 296.0 +- 9.1 uN"


def test_the_batch_table_heads_with_a_nested_result():
    """`capillab analyze FILES --csv` shows granular-evaporation's drying rate (a nested
    result) with its units, as it shows the other protocols' headline numbers."""
    from capillab.daq.batch import headline

    row = headline({"file": "/runs/g.h5", "protocol": "granular-evaporation", "status": "completed",
                    "ok": True, "result": {"evaporation": {"rate": 1.888e-8, "rate_std": 2.0e-10},
                                           "units": {"rate": "kg/s"}}})
    assert row["evaporation.rate"] == 1.888e-8 and row["units"]["evaporation.rate_std"] == "kg/s"
