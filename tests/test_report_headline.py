"""Reports (issue 28): a protocol with no figure of its own gets its headline relation (its
NEXUS_PLOT) with error bars and the model curve; the PDF carries the HTML's tables."""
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
