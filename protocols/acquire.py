"""Block acquisition shared by the protocols that read a buffered VoltageInput."""
from __future__ import annotations

from contextlib import closing, contextmanager

import numpy as np

from capillab import clock
from capillab.daq.errors import RunFailed


def guarded_force(ctx, force, data):
    """The force (N) of one block from the sensor's channel, checked against its rating: an
    overload fails the run, naming the instrument."""
    from capillab.drivers.analog_sensors import Overload

    F = force.to_force(data[force.channel])
    try:
        force.guard(F)
    except Overload as exc:
        raise RunFailed(f"{ctx.instruments.describe('force')}: {exc}") from None
    return F


@contextmanager
def blocks(ctx, daq, rate: float, total: int, block: int):
    """Start ``daq`` at ``rate`` and give an iterator of (times on the run clock, data of
    shape (channels, n)) that ends after exactly ``total`` samples, with a checkpoint after
    every block; the input is stopped however the loop ends."""
    def gen():
        t_call = clock.now()
        daq.start(rate, block)
        t_started = clock.now()
        got = 0
        expected = None
        try:
            while got < total:
                b = daq.read_block(timeout=3 * block / rate + 0.5)
                if expected is None and not (t_call - 0.5 * block / rate <= b.t0
                                             <= t_started + 0.5 * block / rate):
                    raise RunFailed(f"{daq.name}: samples lost: the first block starts "
                                    f"{(b.t0 - t_started) * 1e3:.1f} ms after the acquisition did")
                if expected is not None and abs(b.t0 - expected) > 0.5 / b.rate:
                    raise RunFailed(f"{daq.name}: samples lost: the block starts "
                                    f"{(b.t0 - expected) * 1e3:.1f} ms after the previous one ended")
                expected = b.t0 + b.n / b.rate
                n = min(b.n, total - got)
                yield ctx.run_time(b.t0) + np.arange(n) / b.rate, b.data[:, :n]
                got += n
                ctx.checkpoint()
        finally:
            daq.stop()

    with closing(gen()) as it:
        yield it
