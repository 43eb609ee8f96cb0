"""Block acquisition shared by the protocols that read a buffered VoltageInput."""
from __future__ import annotations

from contextlib import closing, contextmanager

import numpy as np


@contextmanager
def blocks(ctx, daq, rate: float, total: int, block: int):
    """Start ``daq`` at ``rate`` and give an iterator of (times on the run clock, data of
    shape (channels, n)) that ends after exactly ``total`` samples, with a checkpoint after
    every block; the input is stopped however the loop ends."""
    def gen():
        daq.start(rate, block)
        got = 0
        try:
            while got < total:
                b = daq.read_block(timeout=max(5.0, 10 * block / rate))
                n = min(b.n, total - got)
                yield ctx.run_time(b.t0) + np.arange(n) / b.rate, b.data[:, :n]
                got += n
                ctx.checkpoint()
        finally:
            daq.stop()

    with closing(gen()) as it:
        yield it
