"""Format 1.1: events carry a numeric value and units (issue 10 item 6); streams are flushed to
one flush point and unfinished files are read to their last full flush, and the pull-off
analysis tolerates streams of unequal length (issue 11 item 7)."""
import math

import h5py
import numpy as np
import pytest

from capillab.analysis import pulloff
from capillab.analysis.events import EventKind
from capillab.analysis.runfile import Event, Run, Stream, read_run
from capillab.daq.recorder import RunRecorder


def _recorder(path, streams=None, **kw):
    return RunRecorder(path, "pull-off", {}, streams or {"force": "N", "deflection": "m"}, **kw)


# --- events as data ---------------------------------------------------------------------------------
def test_events_carry_value_and_units(tmp_path):
    path = tmp_path / "ev.h5"
    rec = _recorder(path)
    rec.event(EventKind.CONTACT, 1.5, 0, "force threshold", value=-2.5e-5, units="N")
    rec.event("mass", 2.0, 1, "proof mass", 1e-6, "kg")           # all positional
    rec.event("step", 2.5, -1, "hello")                              # the old positional call
    rec.event(EventKind.TARE)                                        # time from the clock
    assert rec.taps.events[0][4:] == (-2.5e-5, b"N")
    rec.close("completed")
    events = read_run(path).events
    assert [e.kind for e in events] == ["contact", "mass", "step", "tare"]
    assert (events[0].time, events[0].cycle, events[0].detail) == (1.5, 0, "force threshold")
    assert (events[0].value, events[0].units) == (-2.5e-5, "N")
    assert (events[1].value, events[1].units, events[1].cycle) == (1e-6, "kg", 1)
    assert math.isnan(events[2].value) and events[2].units == ""
    assert 0 <= events[3].time < 60 and math.isnan(events[3].value)
    assert read_run(path).events_of(EventKind.MASS) == [events[1]]
    with h5py.File(path, "r") as f:
        assert f.attrs["format_version"] == "1.2"
        assert f["events"].dtype["value"] == np.dtype("<f8")


def test_bad_events_are_refused(tmp_path):
    rec = _recorder(tmp_path / "bad.h5")
    with pytest.raises(ValueError, match="longer than 24"):
        rec.event("k" * 25)
    with pytest.raises(ValueError, match="non-empty"):
        rec.event("")
    with pytest.raises(ValueError, match="non-empty"):
        rec.event(3)
    with pytest.raises(ValueError, match="not ASCII"):
        rec.event("kontakt\u00e9")
    with pytest.raises(ValueError, match="units"):
        rec.event("mass", value=1.0, units="kilograms per cubic m")
    with pytest.raises(ValueError):
        rec.event("mass", value="heavy")
    rec.close("completed")
    assert read_run(tmp_path / "bad.h5").events == []


def test_format_1_0_files_still_read(tmp_path):
    """A file as format 1.0 wrote it: no value/units in events, no flush_points."""
    path = tmp_path / "old.h5"
    old = np.dtype([("time", "<f8"), ("kind", "S24"), ("cycle", "<i4"), ("detail", "S232")])
    with h5py.File(path, "w") as f:
        f.attrs.update({"format": "capillab-run", "format_version": "1.0", "protocol": "pull-off",
                        "status": "running"})
        g = f.create_group("streams/force")
        g.attrs["units"] = "N"
        g["time"] = np.arange(5.0)
        g["value"] = np.arange(4.0)                                  # a crash between the writes
        f["events"] = np.array([(1.0, b"contact", 0, b"force -1e-4 N")], dtype=old)
    run = read_run(path)
    assert run.attrs["format_version"] == "1.0" and run.flushed is None
    assert len(run.streams["force"].time) == len(run.streams["force"].value) == 4
    e = run.events[0]
    assert (e.kind, e.cycle, e.detail, e.units) == ("contact", 0, "force -1e-4 N", "")
    assert math.isnan(e.value)


# --- one flush point ----------------------------------------------------------------------------------
def test_streams_sampled_together_are_flushed_together(tmp_path):
    """Every flush (one per record here) leaves force and deflection of equal length: the force
    sample recorded just before a flush waits for its deflection sample."""
    path = tmp_path / "together.h5"
    rec = _recorder(path, flush_interval=0.0)
    with h5py.File(path, "r", swmr=True) as f:
        lengths = set()
        for i in range(40):
            rec.record("force", i * 1e-3, float(i))
            for name in ("force", "deflection"):
                f[f"streams/{name}/value"].refresh()
            lengths.add((f["streams/force/value"].shape[0], f["streams/deflection/value"].shape[0]))
            rec.record("deflection", i * 1e-3, -float(i))
        assert all(a == b for a, b in lengths) and max(lengths)[0] >= 38
        f["flush_points"].refresh()
        points = f["flush_points"][...]
    rec.close("completed")
    assert np.all(np.diff(points[:, 0]) >= 0)                   # flush points never go back
    assert np.array_equal(points[:, 1], points[:, 2])


def test_a_stream_that_stopped_does_not_hold_the_others_back(tmp_path):
    path = tmp_path / "stale.h5"
    rec = _recorder(path, {"force": "N", "slow": "K"}, flush_interval=0.0)
    rec.hold = 0.0                   # a stream with no new sample is stale at once
    rec.record("slow", -5.0, 293.0)
    for i in range(10):
        rec.record("force", i * 1e-3, float(i))
    with h5py.File(path, "r", swmr=True) as f:
        assert f["streams/force/value"].shape[0] == 10
        assert f["streams/slow/value"].shape[0] == 1
    rec.close("completed")


def test_unfinished_files_are_read_to_the_last_full_flush(tmp_path):
    """A kill after one stream of a flush was written: the reader cuts at the flush before."""
    path = tmp_path / "cut.h5"
    rec = _recorder(path)
    rec.record_block("force", np.arange(20) * 1e-3, np.arange(20.0))
    rec.record_block("deflection", np.arange(20) * 1e-3, np.arange(20.0))
    rec.close("completed")
    with h5py.File(path, "r+") as f:
        for key in ("time", "value"):
            f["streams/force"][key].resize((25,))
    assert len(read_run(path).streams["force"].time) == 25      # a closed file: as it is
    with h5py.File(path, "r+") as f:
        f.attrs["status"] = "running"
    run = read_run(path)
    assert run.unfinished and run.flushed == {"force": 20, "deflection": 20}
    assert len(run.streams["force"].time) == 20


# --- pull-off analysis of an unfinished run ------------------------------------------------------------
def _pulloff_run(status, crash_at=None):
    """Two synthetic cycles: approach, contact, retract, a force dip, rupture, retracted."""
    t = np.arange(0, 20.0, 0.01)
    force = np.zeros_like(t)
    pos = np.where(t % 10 < 4, 1e-4 * (t % 10), 4e-4 - 1e-4 * ((t % 10) - 4))
    for c, (t_retract, t_rupture) in enumerate(((4.0, 6.0), (14.0, 16.0))):
        ramp = (t >= t_retract) & (t < t_rupture)
        force[ramp] = -1e-4 * (1 + c) * (t[ramp] - t_retract) / (t_rupture - t_retract)
    events = []
    for c in (0, 1):
        base = 10.0 * c
        for kind, dt in (("approach", 0.1), ("contact", 2.0), ("retract", 4.0), ("rupture", 6.0),
                         ("retracted", 9.0)):
            events.append(Event(base + dt, kind, c, ""))
    defl = np.zeros_like(t)
    if crash_at is not None:
        keep = t <= crash_at
        events = [e for e in events if e.time <= crash_at]
        t_f, f_f = t[keep], force[keep]
        n_d = int(keep.sum()) - 1                  # the deflection one sample behind (1.0 bug)
        streams = {"force": Stream("force", t_f, f_f, "N", 100.0),
                   "deflection": Stream("deflection", t[:n_d], defl[:n_d], "m", 100.0),
                   "stage_position": Stream("stage_position", t[keep], pos[keep], "m", 100.0)}
    else:
        streams = {"force": Stream("force", t, force, "N", 100.0),
                   "deflection": Stream("deflection", t, defl, "m", 100.0),
                   "stage_position": Stream("stage_position", t, pos, "m", 100.0)}
    return Run(path="synthetic.h5", attrs={"status": status, "protocol": "pull-off"},
               streams=streams, events=events)


def test_pulloff_analysis_of_a_crashed_run_keeps_completed_cycles():
    whole = pulloff.analyze_run(_pulloff_run("completed"))
    assert whole["cycles"] == 2 and "unfinished" not in whole
    assert whole["pull_off_force"] == pytest.approx([1e-4, 2e-4], rel=0.02)
    crashed = pulloff.analyze_run(_pulloff_run("running", crash_at=15.0))   # mid cycle 2
    assert crashed["unfinished"] is True and crashed["cycles"] == 1
    assert crashed["incomplete_cycles"] == 1
    assert crashed["pull_off_force"] == pytest.approx(whole["pull_off_force"][:1])
    # cut right at the second "retracted": the cycle counts only when data goes on past it
    assert pulloff.analyze_run(_pulloff_run("crashed", crash_at=9.0))["cycles"] == 0
    assert pulloff.analyze_run(_pulloff_run("crashed", crash_at=9.5))["cycles"] == 1


def test_pulloff_deflection_on_other_times_is_interpolated():
    run = _pulloff_run("completed")
    d = run.streams["deflection"]
    run.streams["deflection"] = Stream("deflection", d.time + 0.005, d.value + 1e-6, "m", 100.0)
    out = pulloff.analyze_run(run)
    assert out["cycles"] == 2
