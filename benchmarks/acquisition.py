"""Driver round-trip rates against the simulated bench (pty for the LK-G, TCP for the
C-863), and the recorder's append rate. Prints figures; not a test.

    python benchmarks/acquisition.py
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

from capillab.daq.recorder import RunRecorder
from capillab.drivers.keyence_lkg import KeyenceLKG
from capillab.drivers.pi_gcs import PIGCS2
from capillab.drivers.transport import open_transport
from capillab.simulators.bench import SimulatedBench


def rate(fn, seconds=2.0):
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


def main() -> None:
    bench = SimulatedBench.start("pull-off")
    try:
        lkg = KeyenceLKG(open_transport(bench.config["instruments"]["beam_sensor"]["url"], "lkg"))
        stage = PIGCS2(open_transport(bench.config["instruments"]["stage"]["url"], "c863"), "c863", "C-863")
        print(f"LK-G3000 M1 single reads over a pty:    {rate(lkg.read):8.0f} /s")
        print(f"C-863 POS? over TCP:                    {rate(stage.position):8.0f} /s")
        print(f"pull-off loop (M1 + POS?):              {rate(lambda: (lkg.read(), stage.position())):8.0f} /s")
        lkg.set_sampling_period(20e-6)
        lkg.configure_storage(65536)
        lkg.storage_clear()
        lkg.storage_start()
        time.sleep(65536 * 20e-6 + 0.05)
        lkg.storage_stop()
        t0 = time.perf_counter()
        n = sum(len(c) for c in lkg.storage_download_chunks(chunk=8192))
        dt = time.perf_counter() - t0
        print(f"LK-G storage at 20 us: {n} points downloaded in {dt:.2f} s ({n / dt:.0f} points/s)")
        lkg.close()
        stage.close()
    finally:
        bench.stop()
    with tempfile.TemporaryDirectory() as tmp:
        rec = RunRecorder(Path(tmp) / "bench.h5", "stream", {}, {"a": "V", "b": "V"})
        import numpy as np

        block = np.arange(10000, dtype=float)
        t0 = time.perf_counter()
        for i in range(100):
            rec.record_block("a", block + i, block)
            rec.record_block("b", block + i, block)
            rec.flush()
        dt = time.perf_counter() - t0
        rec.close("completed")
        print(f"recorder, 2 streams x 1e6 samples with a flush per block: {2e6 / dt:.3g} samples/s")


if __name__ == "__main__":
    main()
