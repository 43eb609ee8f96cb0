"""Issue 25: the scored results of the fixed protocols are honest (|z| <= 3 against the
simulated world's drawn truth) and each budget lists its components."""
from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

from capillab.analysis.budget import combine, component, relative

_spec = importlib.util.spec_from_file_location("scores", Path(__file__).parents[1] / "benchmarks" / "scores.py")
scores = importlib.util.module_from_spec(_spec)
sys.modules["scores"] = scores          # its dataclasses look their module up
_spec.loader.exec_module(scores)


def test_combine_lists_components_largest_first():
    std, comps = combine([component("a", "A", 1.0, 0.1, 1.0, "scatter"),
                          relative("scale", "B", 0.01, 10.0, "bench file", value=2.0, power=3.0)])
    assert [c["name"] for c in comps] == ["scale", "a"]
    assert std == pytest.approx(math.hypot(0.1, 0.3))
    assert sum(c["percent"] for c in comps) == pytest.approx(100.0)
    for c in comps:
        assert {"name", "type", "value", "std", "sensitivity", "contribution", "percent", "source"} <= set(c)


@pytest.mark.parametrize("protocol,seed", [("pull-off", 2), ("lateral-static", 2), ("calibrate-shuttle", 3)])
def test_scored_results_are_honest(tmp_path, protocol, seed):
    overrides = {"cycles": 1} if protocol == "pull-off" else {}
    rows, problem = scores.run_one(protocol, seed, str(tmp_path), overrides)
    assert not problem
    assert rows
    headline = [r for r in rows if r["result"] != "stiffness_resonance"]   # the fit-only sub-result
    bad = [r for r in headline if scores.bad(r)]
    assert not bad, bad


def test_pull_off_budget_components(tmp_path):
    from capillab.daq.session import RunRequest, run_session

    o = run_session(RunRequest("pull-off", sim=True, seed=1, out_dir=str(tmp_path), assume_yes=True,
                               overrides={"cycles": 1}))
    r = o.analysis
    names = {c["name"] for c in r["volume_budget"][0]}
    assert "pixel size" in names
    assert {c["source"] for c in r["volume_budget"][0]} >= {"bench file [instruments.camera] pixel_size_tolerance"}
    assert {c["name"] for c in r["rupture_distance_budget"][0]} >= {
        "sampling bracket (last bridged to first broken sample)", "stage lost motion on the reversal"}
    assert r["rupture_distance_std"][0] > 0
    assert "beam stiffness" in {c["name"] for c in r["pull_off_force_budget"][0]}
