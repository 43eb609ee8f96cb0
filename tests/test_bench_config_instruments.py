"""One end-to-end check per instrument family through a bench config: the daq layer opens
each from its table, talks to its simulator (or files), and reads an identity and a value."""
import numpy as np
import pytest

from capillab.analysis.image.io import write_image
from capillab.daq.errors import ConfigError
from capillab.daq.instruments import Instruments
from capillab.drivers.errors import ConnectionFailed
from capillab.simulators.bench import SimulatedBench


@pytest.mark.parametrize("name", ["pi-e816", "keysight-34461a", "agilent-33220a", "keyence-lkg5000", "pi-e709"])
def test_served_instrument_through_its_bench_config(name):
    bench = SimulatedBench.start(name)
    # the instruments' own waits are checked where they are the point (test_scpi_dmm.py,
    # test_keyence_roundtrip.py, test_sim_keyence.py): here a 34461A reading takes a tenth of its
    # 0.4 s, and the LK-G5000 restarts measuring in 0.1 s instead of 0.6 s
    if name == "keysight-34461a":
        bench.instrument.time_scale = 0.1
    elif name == "keyence-lkg5000":
        bench.instrument.r0_delay = 0.1
    try:
        inst = Instruments(bench.config)
        inst.connect()
        dev = inst.by_name[name]
        ident = dev.identity()
        assert ident["instrument"] == name
        if name == "pi-e816":
            dev.servo(True)
            dev.move_to(10e-6)
            dev.wait_on_target(timeout=1)
            assert dev.position() == pytest.approx(10e-6, abs=1e-8)
        elif name == "keysight-34461a":
            assert abs(dev.read()[0]) < 1e-3
        elif name == "agilent-33220a":
            dev.sine(100.0, 1.0)
            assert dev.output_on() and bench.instrument.freq == 100.0
        elif name == "keyence-lkg5000":
            assert abs(dev.read()) < 1e-6
        else:
            assert dev.limits() == pytest.approx((0.0, 200e-6))
        assert all(r.ok for r in inst.stop_all())
        inst.close()
    finally:
        bench.stop()


def test_folder_camera_and_ni_through_the_bench_config(tmp_path):
    write_image(tmp_path / "a.png", np.full((8, 8), 1.0))
    inst = Instruments({"instruments": {"cam": {"driver": "folder-camera", "folder": str(tmp_path),
                                                "pixel_size": "2um"}}})
    inst.connect()
    frame = inst.by_name["cam"].grab()
    assert frame.pixel_size == pytest.approx(2e-6) and frame.image.shape == (8, 8)
    ni = Instruments({"instruments": {"ai": {"driver": "nidaq", "channels": ["Dev1/ai0"]}}})
    try:
        ni.connect()
    except ConnectionFailed as exc:
        assert "nidaqmx" in str(exc) or "NI-DAQmx" in str(exc)
    else:
        pytest.skip("an NI-DAQmx device is present")
    with pytest.raises(ConfigError, match="channels"):
        Instruments({"instruments": {"ai": {"driver": "nidaq"}}})


def test_a_run_on_a_served_simulated_bench_is_recorded_as_simulated(tmp_path):
    """The bench file `capillab sim serve` prints says `[bench] simulated = true`: a run on it
    is a simulated run in its file and in the catalogue, not a measurement."""
    from capillab.analysis.runfile import read_run
    from capillab.daq.session import RunRequest, run_session
    from capillab.simulators.bench import SimulatedBench

    bench = SimulatedBench.start("camera")
    try:
        path = tmp_path / "camera.toml"
        path.write_text(bench.toml)
        out = run_session(RunRequest("calibrate-camera", bench_file=str(path), out_dir=str(tmp_path),
                                     assume_yes=True, overrides={"frames": 2}))
    finally:
        bench.stop()
    assert out.status == "completed", out.reason
    assert read_run(out.run_file, attrs_only=True).meta("simulated") is True
