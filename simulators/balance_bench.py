"""Benches built round the simulated MT-SICS balance (simulators/balance_sim.py).

``single``: the balance alone (``capillab sim serve mettler-balance``), a pan on which the
world places and removes masses by hand (``place(mass)``, ``remove()``) and opens the door on
draughts (``set_draught(std)``). Served on a pty (or TCP with ``--listen``) like the other
serial instruments; its bench config names the ``mettler-sics`` driver.
"""
from __future__ import annotations

import threading

from .balance_sim import BalanceConfig, BalancePtyServer, MTSICSBalanceSim


class PanWorld:
    """What lies on the pan: masses placed by hand, each from the instant it is placed."""

    def __init__(self, mass: float = 0.0):
        self.lock = threading.Lock()
        self.events: list[tuple[float, float]] = [(float("-inf"), float(mass))]
        self.balance: MTSICSBalanceSim | None = None
        self.truth: dict = {}

    def load(self, t: float) -> float:
        with self.lock:
            value = 0.0
            for when, mass in self.events:
                if when <= t:
                    value = mass
            return value

    def place(self, mass: float) -> None:
        if not mass >= 0:
            raise ValueError(f"a mass on the pan must be >= 0 kg, got {mass}")
        with self.lock:
            self.events.append((self.balance.now(), float(mass)))

    def remove(self) -> None:
        self.place(0.0)

    def set_draught(self, std: float) -> None:
        self.balance.set_draught(std)


def single(bench_cls, listen, host, parts, seed: int | None = None):
    """The balance alone; ``bench.instrument`` is the simulated balance, ``bench.world`` its pan."""
    from .server import TcpServer, parse_listen

    world = PanWorld(0.0)
    cfg = BalanceConfig(seed=parts.seed if parts is not None else 1)
    inst = MTSICSBalanceSim(world.load, cfg)
    world.balance = inst
    world.truth = {"balance": {"capacity": cfg.capacity, "readability": cfg.readability,
                               "drift_rate": cfg.drift_rate, "noise": cfg.noise, "serial": cfg.serial}}
    if not listen or listen == "pty":
        server = BalancePtyServer(inst)
        url = server.url
    else:
        where = parse_listen(listen)
        server = TcpServer(inst, where[0], where[1])
        url = f"serial+socket://{server.host}:{server.port}"
    config = {"bench": {"name": "mettler-balance", "simulated": True},
              "instruments": {"mettler-balance": {"driver": "mettler-sics", "url": url}}}
    bench = bench_cls(world, [server], config)
    bench.instrument = inst
    return bench
