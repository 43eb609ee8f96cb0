"""One registry of simulated benches (simulators/registry.py): every bench and instrument
described is buildable by name, every protocol's bench is one of them, and ``open_bench``
serves a single instrument on the wall clock and a bench in-process on its own clock."""
import pytest

from capillab import protocols
from capillab.simulators import registry
from capillab.simulators.bench import BENCHES, INSTRUMENTS


def test_the_registry_holds_every_described_bench_and_instrument():
    assert list(registry.benches()) == list(BENCHES)
    assert list(registry.instruments()) == list(INSTRUMENTS)


def test_every_protocol_runs_on_a_registered_bench():
    for name in protocols.PROTOCOLS:
        bench = protocols.load(name).BENCH
        assert bench in registry.REGISTRY and not registry.REGISTRY[bench].single, name


def test_open_bench_serves_an_instrument_and_runs_a_bench_in_process():
    from capillab import clock

    single = registry.open_bench("pi-c863")
    try:
        assert single.clock is None and single.servers
        assert single.config["instruments"]
    finally:
        single.stop()
    bench = registry.open_bench("camera")
    try:
        assert bench.clock is not None and clock.current() is bench.clock
        assert set(bench.config["roles"]) and not bench.servers
    finally:
        bench.stop()
    assert clock.current() is not bench.clock


def test_an_unknown_name_is_a_key_error():
    with pytest.raises(KeyError):
        registry.open_bench("no-such-bench")
