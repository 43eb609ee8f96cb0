"""The drying-slope bench (Lambert 2010, sec. 6.8.2): a tray of partially wet sand on the
simulated MT-SICS balance (simulators/balance_sim.py, on its serial line at 9600 baud), and
the back-lit side camera on the heap (simulators/granular_camera.py, in-process); the world is
simulators.granular_world. The operator's steps (pour the grains, add the water and shape the
slope) are the world's ``load_grains`` and ``add_water``.

The balance's zero drift is drawn about zero per bench seed (a lab's temperature drift, 2e-10
kg/s = 0.72 mg/h spread, assumed); the bench file states that spread to the protocol
(``balance_drift_std``), which budgets it.
"""
from __future__ import annotations

from .balance_sim import BalanceConfig, BalancePtyServer, MTSICSBalanceSim
from .granular_camera import SlopeCamera
from .granular_world import DryingSlope, draw_config
from .physics_parts import SPREADS
from .server import serve_serial

DRIFT_SPREAD = 2e-10          # kg/s


def build(bench_cls, host, parts):
    world = DryingSlope(draw_config(parts.seed))
    drift = parts.draw_about_zero("balance_drift_rate", DRIFT_SPREAD)
    cfg = BalanceConfig(seed=parts.seed + 31, drift_rate=drift)
    balance = MTSICSBalanceSim(world.load, cfg)
    balance.t0 = world.t0                 # one bench time for the pan and the heap
    server = serve_serial(balance, host, baudrate=9600, poll=BalancePtyServer.poll)
    nominal = 0.3e-3
    camera = SlopeCamera(world, parts.draw("pixel_size", nominal), nominal, seed=parts.seed + 11)
    config = {
        "bench": {"name": "granular-evaporation", "simulated": True},
        "instruments": {
            "balance": {"driver": "mettler-sics", "url": server.url, "model": f"Mettler Toledo {cfg.model}"},
            "camera": {"driver": "simulated-camera", "pixel_size": nominal,
                       "pixel_size_tolerance": SPREADS["pixel_size"],
                       "frame_size": [camera.height, camera.width]},
        },
        "roles": {"balance": "balance", "camera": "camera"},
        "sample": {"name": "partially wet quartz sand slope (simulated), Lambert 2010 fig. 6.40",
                   "liquid": "water"},
        "protocol": {"balance_drift_std": DRIFT_SPREAD},
    }
    world.camera = camera
    world.truth.update(parts.truth())
    world.truth.update({"pixel_size": camera.true_pixel_size,
                        "balance": {"drift_rate": drift, "noise": cfg.noise, "readability": cfg.readability,
                                    "tray_mass": world.cfg.tray_mass}})
    return bench_cls(world, [server], config, {"camera": camera})
