"""A protocol's checks of its settings alone (``Protocol.check_settings``) run before the
simulated bench starts: a bad value is one line naming ``settings.<key>``, exit 2, and nothing
is opened (no "starting the simulated ... bench" line, no run file). Settings declared with
units take them (harmonic's frequencies, ``each="Hz"``). No run is made here."""
from __future__ import annotations

import pytest
from clirun import run_cli
from shared_runs import SettingsReads

from capillab import protocols
from capillab.daq.settings import resolve_settings


@pytest.fixture(scope="module")
def bench_tables():
    """Each simulated bench's ``[protocol]`` table keys (in-process, started and stopped:
    milliseconds each)."""
    from capillab.simulators.registry import open_bench

    out = {}
    for bench in sorted({protocols.load(n).BENCH for n in protocols.PROTOCOLS}):
        sim = open_bench(bench, in_process=True, seed=1)
        try:
            out[bench] = set(sim.config.get("protocol") or {})
        finally:
            sim.stop()
    return out


@pytest.mark.parametrize("name", list(protocols.PROTOCOLS))
def test_defaults_pass_and_no_bench_supplied_setting_is_read_early(bench_tables, name):
    """The early check sees the schema's defaults where the bench will give a value: it must
    read none of the keys the protocol's simulated bench supplies (those are checked after the
    bench starts, in the constructor), or it could refuse what the bench makes right."""
    cls = protocols.load(name)
    read: set[str] = set()
    settings = SettingsReads(resolve_settings(cls.SETTINGS, complete=False), read)
    assert cls.check_settings(settings) == []
    assert not read & bench_tables[cls.BENCH], (name, read & bench_tables[cls.BENCH])


@pytest.mark.parametrize("args, line", [
    (["harmonic", "--set", "frequencies=1Hz:1um:3"], "settings.frequencies: '1um' is not a quantity in Hz"),
    (["harmonic", "--set", "frequencies=1kHz,0Hz"], "settings.frequencies: '0Hz' must be > 0 Hz, got 0 Hz"),
    (["harmonic", "--set", "frequencies=1Hz:1kHz:x"], "settings.frequencies: count in '1Hz:1kHz:x' must be an integer"),
    (["lateral-static", "--set", "shifts=0um:60um:1"],
     "settings.shifts: at least three shifts are needed for a slope, got 1 ('0um:60um:1')"),
    (["granular-evaporation", "--set", "duration=10s", "--set", "mass_interval=1s"],
     "settings.frame_interval: 600 s exceeds duration (10 s): no frame of the slope otherwise"),
    (["calibrate-flexure", "--set", "masses=0,1g,2g,1g"], "settings.masses: at least four different masses"),
    (["capillary-rise", "--set", "min_record=2s"], "settings.min_record: must not exceed max_duration (1.5 s)"),
])
def test_a_bad_setting_is_refused_before_the_bench_starts(tmp_path, args, line):
    code, out, err = run_cli("-v", "run", *args, "--sim", "--out", str(tmp_path / "runs"))
    lines = [s for s in err.splitlines() if s.strip()]
    assert (code, out) == (2, "")
    assert len(lines) == 1 and lines[0].startswith(f"capillab: {line}"), err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_granular_evaporation_lists_both_interval_problems(tmp_path):
    code, _, err = run_cli("run", "granular-evaporation", "--sim", "--set", "duration=10s", "--out", str(tmp_path))
    assert code == 2
    assert [s.split(":")[1].strip() for s in err.splitlines()] == ["settings.frame_interval", "settings.mass_interval"]


def test_frequencies_take_the_units_they_are_declared_with():
    from capillab.protocols.harmonic import Harmonic, parse_frequencies

    assert parse_frequencies("1Hz:1kHz:3") == pytest.approx([1.0, 31.6227766, 1000.0])
    assert parse_frequencies("1kHz, 2kHz") == pytest.approx([1000.0, 2000.0])
    assert parse_frequencies("50:1000:3") == pytest.approx([50.0, 223.6067977, 1000.0])     # bare Hz
    settings = resolve_settings(Harmonic.SETTINGS, {"frequencies": "10Hz:0.1kHz:2"})
    assert Harmonic.check_settings(settings) == []
    assert Harmonic(settings).freqs == pytest.approx([10.0, 100.0])
