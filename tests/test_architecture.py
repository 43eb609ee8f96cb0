"""The seams of issue 10: one registry, capabilities checked before anything moves, strict
bench files, and no capability probing in protocols or the engine."""
import re
from pathlib import Path

import pytest

from capillab.daq.bench import check_bench, check_roles
from capillab.daq.errors import ConfigError
from capillab.daq.instruments import Instruments
from capillab.drivers import registry
from capillab.drivers.interfaces import Positioner, Referenceable
from capillab.simulators.bench import SimulatedBench

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("bench", ["pull-off", "harmonic", "lateral", "camera", "stream"])
def test_every_opened_instrument_has_the_capabilities_its_spec_declares(bench):
    sim = SimulatedBench.start(bench)
    try:
        inst = Instruments(sim.config, in_process=sim.in_process)
        inst.connect()
        try:
            for name, obj in inst.by_name.items():
                spec = inst.bench.specs[name]
                for cap in spec.capabilities:
                    assert isinstance(obj, cap), f"{name} ({spec.name}) is not a {cap.__name__}"
        finally:
            inst.close()
    finally:
        sim.stop()


def test_every_registry_line_resolves_to_a_spec_of_that_name():
    for name in registry.driver_names():
        spec = registry.spec(name)
        assert spec.name == name
        assert spec.capabilities


def test_gcs1_stage_is_a_positioner_but_not_referenceable():
    bench = check_bench({"instruments": {"stage": {"driver": "pi-gcs1", "url": "serial:///dev/null"}},
                         "roles": {"stage": "stage"}})
    check_roles(bench, {"stage": (Positioner,)})
    with pytest.raises(ConfigError) as err:
        check_roles(bench, {"stage": (Positioner, Referenceable)})
    assert err.value.problems == ["roles.stage: instrument 'stage' (driver pi-gcs1) is not a Referenceable"]


def test_bench_file_problems_are_all_reported_with_their_paths():
    raw = {"instruments": {"stage": {"driver": "pi-gcs2", "url": "tcp://127.0.0.1:1", "baud": 9600},
                           "beam": {"driver": "cantilever", "sensor": "nothere", "stiffness": "-3 N/m"},
                           "x": {"driver": "pi-gcs3"}},
           "roles": {"stage": "stag"}, "intrelocks": {}}
    with pytest.raises(ConfigError) as err:
        check_bench(raw)
    problems = err.value.problems
    assert "intrelocks: unknown table (did you mean 'interlocks'?)" in problems
    assert "instruments.stage.baud: unknown key" in problems
    assert any(p.startswith("instruments.beam.stiffness: must be > 0") for p in problems)
    assert "instruments.x.driver: unknown driver 'pi-gcs3' (did you mean 'pi-gcs2'?)" in problems
    assert any(p.startswith("roles.stage: names unknown instrument 'stag'") for p in problems)


def test_a_missing_capability_is_refused_before_any_file_is_made(tmp_path):
    from capillab.daq.session import RunRequest, prepare

    bench = tmp_path / "b.toml"
    bench.write_text('[instruments.cam]\ndriver = "folder-camera"\nfolder = "x"\n'
                     '[roles]\nstage = "cam"\nforce = "cam"\n'
                     '[protocol]\napproach_start = 2e-3\napproach_limit = 1e-3\n')
    out = tmp_path / "runs"
    with pytest.raises(ConfigError) as err:
        prepare(RunRequest("pull-off", bench_file=str(bench), out_dir=str(out)))
    assert any("roles.stage: instrument 'cam' (driver folder-camera) is not a Positioner" in p
               for p in err.value.problems)
    assert not out.exists()


def test_sim_and_bench_together_are_refused():
    from capillab.daq.session import RunRequest, prepare

    with pytest.raises(ConfigError, match="--sim and --bench"):
        prepare(RunRequest("pull-off", bench_file="x.toml", sim=True))


PROBE = re.compile(r"\b(hasattr|getattr)\(")


@pytest.mark.parametrize("folder", ["protocols", "daq", "drivers"])
def test_no_capability_probing(folder):
    """Capabilities are asked for by type; hasattr/getattr are left only where they read
    argparse namespaces or modules by name, or bridge versions of a third-party library
    (marked ``# compat:``)."""
    allowed = {"daq/model_cli.py", "drivers/registry.py", "protocols/__init__.py"}
    hits = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        if rel in allowed:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if PROBE.search(line) and "# compat:" not in line:
                hits.append(f"{rel}:{n}: {line.strip()}")
    assert hits == []


# every layer may read the run's clock; drivers and simulators meet on in-process links
TIME = ("capillab.clock", "capillab.loopback")
ALLOWED = {   # docs/design.md section 1, with this round's corrections
    "drivers": ("capillab.drivers", "capillab.quantities", "capillab", *TIME),
    "simulators": ("capillab.simulators", "capillab.analysis.liquids", "capillab", *TIME),
    "analysis": ("capillab.analysis", "capillab.quantities", "capillab", "capillab.clock"),
}


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layers_import_only_what_the_design_allows(layer):
    import ast

    bad = []
    for path in sorted((ROOT / layer).rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
                if node.module == "capillab.analysis":
                    names = [f"capillab.analysis.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for n in names:
                if n.startswith("capillab") and not any(
                        n == a or (n.startswith(a + ".") and a != "capillab") for a in ALLOWED[layer]):
                    if n == "capillab" or n.startswith("capillab.__"):
                        continue
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {n}")
    assert sorted(set(bad)) == []
