"""The shortest settings that still give each protocol's analysis what it needs, for tests that
run every protocol once on its simulated bench (tests/test_nexus_protocols.py).

They were found on a loaded machine, before the simulated bench had a clock of its own: the
camera's memory holds 4096 frames, so a slow reader looked at frames older than the stage's
state (capillary-rise now decides "no contact" only on a frame exposed after the stage was seen
at the limit), and calibrate-force-sensor piled its loads up when it read blocks faster than real
time (it now spaces them by the period). On the simulated clock load changes only the wall time;
`benchmarks/load.py` runs the README's commands beside busy processes.

Short, yet complete: `python benchmarks/short_runs.py` runs every protocol with its default
settings and lists any dataset or event kind that the run of ``every_protocol()`` lacks.
"""
from shared_runs import scores_module

#: the shortest settings that still give each analysis what it needs
RUNS = [
    ("pull-off", {"cycles": 1, "dwell": 0.05, "approach_speed": 1e-3, "retract_speed": 1e-3, "travel_speed": 5e-3}),
    ("harmonic", {"frequencies": "50:1000:3", "min_duration": 0.05, "cycles": 3, "settle_cycles": 1}),
    ("lateral-static", {"shifts": "0um:60um:3", "settle": 0.1, "record_time": 0.1}),
    ("lateral-dynamic", {"repeats": 1, "record_time": 1.0}),
    ("calibrate-beam", {"masses": "0,10mg,20mg", "samples": 10, "settle": 0.05}),
    ("calibrate-shuttle", {"ring_time": 1.0, "force_time": 1.0}),
    ("calibrate-camera", {"frames": 2}),
    ("stream", {"duration": 0.2}),
    ("calibrate-force-sensor", {"steps": 2}),
    ("calibrate-lever", {"thermal_time": 0.2}),
    ("acoustic-wire", {"return_sweep": False, "step": 1.2e-3}),
    ("capillary-rise", {"max_duration": 0.3, "min_record": 0.2, "approach_speed": 5e-3, "reference_frames": 2}),
    # a simulated day sampled coarsely (a weighing every 10 min, a frame every 20 min), the runs
    # of tests/test_granular_evaporation.py: seed 1's is shared with the every-protocol checks
    ("granular-evaporation", {"mass_interval": 600, "frame_interval": 1200}),
]


def every_protocol() -> dict[str, tuple[int | None, dict]]:
    """(bench seed, settings) of each protocol's run in the every-protocol file checks: the seeds
    table's own short runs where it has them (benchmarks/scores.py LIGHT; seed 1's run is made
    once for the table, the file checks and tests/test_budgets.py, and the one-cycle pull-off
    writes every dataset and event kind a default run does), RUNS for the others; protocols in
    neither run on their defaults."""
    plan = {name: (1, dict(v)) for name, v in RUNS}
    plan.update({name: (1, dict(v)) for name, v in scores_module().LIGHT.items()})
    # the default run of tests/test_nano_e2e.py (default seed): a shorter one without the
    # lever's calibration lacks its records and events (force curve, thermal record), and the
    # default plot (the force against humidity) needs two humidities or more
    plan["afm-pull-off"] = (None, {})
    return plan
