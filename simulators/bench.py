"""Simulated benches and single instruments, and the bench config (TOML) that reaches them.

``SimulatedBench.start("pull-off")`` builds the world, serves each instrument on its own
transport (LK-G3000 on a pty, C-863 and E-709 on TCP) and returns the bench config.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from capillab.clock import SimulatedClock
from capillab.clock import install as install_clock
from capillab.clock import uninstall as uninstall_clock

from .faults import BenchFaults
from .keyence_sim import KeyenceLKGSim
from .physics_parts import SPREADS, Parts
from .pi_sim import PIGCSSim
from .relay_sim import RELAY_BAUD, NumatoRelaySim
from .server import PtyServer, TcpServer, serve_serial, serve_tcp
from .world import PullOffWorld, PullOffWorldConfig

BENCHES = {
    "pull-off": "sphere gripper on an M-126/C-863 stage (+ P-528/E-709), component on a "
                "cantilever beam read by an LK-G10/LK-G3000 (pty)",
    "harmonic": "pinned bridge between 1.5 mm pads; top pad on a piezo (33220A over TCP, amplifier, "
                "stack); LK-G analog displacement and FT-S270 force on one buffered input",
    "lateral": "shuttle (14.8 g on 1 N/m beams) with a 9.4 mm pad over a pad on an M-126/C-863 "
               "stage, R47V500 meniscus; shuttle and pad positions by LC-2440s on one input",
    "lateral-dry": "the same shuttle without liquid, for its calibration",
    "camera": "the back-lit side camera on a liquid bridge between two pads, with a 1 mm slip gauge "
              "for calibration (in-process only)",
    "afm": "nanonewton bench: AFM cantilever (0.8 N/m nominal, 150 nm tip) over mica on a P-528/E-709 "
           "(tcp), optical lever (QP50 diff/sum on an in-process input), environmental box with an HMT330 "
           "and two Alicat MFCs on dry/wet air (ptys)",
    "acoustic": "steel sphere (a = 1 mm) on a 74 um nylon wire in a 39.6 kHz standing-wave levitator "
                "(third mode, L_r = 13.7 mm) driven by a 33220A (tcp) through an amplifier; wire base on a "
                "Newport SMC100 stage (pty) read by an LC-2440; side camera, microphone and LC-2440 levels "
                "in-process",
    "capillary-rise": "a 1.138 mm glass tube on an M-126/C-863 stage over an isopropanol bath, "
                      "back-lit, a 500 frames/s camera (in-process only)",
    "force-sensor": "an FT-S270 on a buffered input with dry pads (no liquid); the operator loads and "
                    "releases its tip (in-process only), for calibrate-force-sensor",
    "shock": "watch shock absorber on two M-126/C-863 axes (z axial, x radial, tcp) against a pivot on a "
             "two-axis flexure (k_z 16.6, k_x 12.1 kN/m), tip deflections by two LC-2440s on one input",
    "shock-flexure": "the same two-axis flexure for its calibration by known masses (bench rotated "
                     "90 deg for x)",
    "contact-angle-hysteresis": "a 0.5 mm stainless-steel gripper (A..L, seeded) on an M-126/C-863 stage over "
                                "a substrate, water bridge, back-lit side camera (in-process only)",
    "gripper-feeding": "the same gripper stage over an L23 tank (the liquid and gripper as the run asks), "
                       "back-lit side camera on the hanging drop (in-process only)",
    "granular-evaporation": "a tray of partially wet sand shaped into a slope on a Mettler Toledo 620 g / 1 mg "
                            "balance (MT-SICS, pty), back-lit side camera on the heap (in-process); the sand "
                            "dries and its face falls in layers",
    "stream": "a buffered analog-input card with two channels: a 10 Hz sine (ai0) and an "
              "FT-S270 on the world's bridge (ai1); in-process only (run --sim)",
}
INSTRUMENTS = {
    "keyence-lkg3000": "Keyence LK-G3000 + LK-G10 head (serial: pty, or tcp)",
    "keyence-lkg5000": "Keyence LK-G5000 variant (serial: pty, or tcp)",
    "pi-c863": "PI C-863 Mercury with an M-126 stage, GCS 2.0 (tcp)",
    "pi-e709": "PI E-709 with a P-528 stage, GCS 2.0 (tcp)",
    "pi-e816": "PI E-816 piezo controller, GCS 1 (serial: pty, or tcp)",
    "agilent-33220a": "Agilent 33220A function generator, SCPI (tcp, VISA TCPIP::...::SOCKET)",
    "keysight-34461a": "Keysight 34461A digital multimeter, SCPI (tcp, VISA TCPIP::...::SOCKET)",
    "vaisala-hmt330": "Vaisala HMT330 humidity transmitter in a humidity box (serial: pty, or tcp)",
    "alicat-mc": "Alicat MC mass-flow controller, unit A, on a humidity box's wet line (serial: pty, or tcp)",
    "numato-relay": "Numato Lab 4-relay USB module, relay 0 on a humidity box's supply valve (serial: pty, or tcp)",
    "mettler-balance": "Mettler Toledo 620 g / 1 mg balance, MT-SICS (serial: pty, or tcp)",
}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_toml(tables: dict) -> str:
    """Write nested dicts of scalars as TOML tables (enough for bench configs)."""
    lines: list[str] = []

    def emit(prefix, table):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        if scalars or not table:
            lines.append(f"[{prefix}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items())
            lines.append("")
        for k, v in table.items():
            if isinstance(v, dict):
                emit(f"{prefix}.{k}", v)

    for name, table in tables.items():
        emit(name, table)
    return "\n".join(lines)


@dataclass
class SimulatedBench(BenchFaults):
    world: object
    servers: list = field(default_factory=list)
    config: dict = field(default_factory=dict)
    in_process: dict = field(default_factory=dict)

    @property
    def toml(self) -> str:
        return to_toml(self.config)

    clock = None             # the in-process bench's SimulatedClock (capillab.clock), or None

    def stop(self) -> None:
        for s in self.servers:
            s.stop()
        if self.clock is not None:
            uninstall_clock(self.clock)

    def _serve_objects(self, host: str) -> None:
        """A served bench's cameras and input cards have no wire protocol of their own: serve
        each on capillab's object link (simulators.object_link) and put its url in the bench
        file, so the file reaches every instrument of the bench."""
        from .object_link import ObjectLink

        for name, obj in self.in_process.items():
            entry = self.config.get("instruments", {}).get(name)
            if entry is None:
                continue
            server = TcpServer(ObjectLink(obj, name), host=host)
            self.servers.append(server)
            entry["url"] = server.url
        if "roles" in self.config:       # a bench (not one instrument): its world performs the steps
            server = TcpServer(ObjectLink(_WorldLink(self), "world"), host=host)
            self.servers.append(server)
            self.config["instruments"]["world"] = {"driver": "simulated-world", "url": server.url}

    def act(self, action: str, **params) -> None:
        """An operator action performed by the world (release the shuttle, hang a mass...)."""
        method = getattr(self.world, action.replace("-", "_"), None)
        if method is None:
            raise ValueError(f"the simulated {self.config['bench']['name']} bench cannot {action!r}")
        method(**params)

    @classmethod
    def start(cls, name: str, listen: str | None = None, world_config: dict | None = None,
              host: str = "127.0.0.1", faults: dict | None = None,
              seed: int | None = None, in_process: bool = False,
              speed: float | None = None) -> SimulatedBench:
        """``faults``: the bench's ``[faults]`` table, instrument name -> spec or list of
        specs (simulators/faults.py), e.g. ``{"stage": "close@after=20:POS\\?"}``. ``seed``
        draws the bench's imperfect parts (simulators.physics_parts); recorded in the world's
        truth.

        ``in_process``: the bench of ``--sim``. Its instruments are served on in-process links
        (``sim://``) and the bench brings its own simulated clock, installed as the process's
        clock (capillab.clock) until ``stop()``: the worlds, the instruments' replies, the
        drivers' timeouts and the run all read it. ``speed`` paces it to the wall clock (None:
        as fast as possible). Without ``in_process`` the bench is served on ptys and TCP on
        the wall clock (``capillab sim serve``)."""
        sim_clock = None
        if in_process:
            sim_clock = SimulatedClock(speed=speed)
            install_clock(sim_clock)
            host = None
        try:
            bench = cls._build(name, listen, world_config, host, seed)
        except BaseException:
            if sim_clock is not None:
                uninstall_clock(sim_clock)
            raise
        bench.clock = sim_clock
        if sim_clock is not None:
            # a bench dropped without stop() (a checked request never run) must not leave its
            # clock as the process's clock
            weakref.finalize(bench, uninstall_clock, sim_clock)
        if not in_process:
            bench._serve_objects(host)
        if faults:
            try:
                bench.set_faults(faults)
            except Exception:
                bench.stop()
                raise
        return bench

    @classmethod
    def _build(cls, name, listen, world_config, host, seed=None) -> SimulatedBench:
        """The bench or instrument ``name`` by its builder in simulators/registry.py."""
        from .registry import REGISTRY, BenchRequest

        spec = REGISTRY[name]
        return spec.build(cls, BenchRequest(name, listen, world_config, host, Parts(seed)))

    @classmethod
    def _pull_off_world(cls, world_config, parts) -> PullOffWorld:
        """The pull-off world with its beam and stages drawn from ``parts``: the world of the
        pull-off and stream benches and of the single instruments."""
        wc = dict(world_config or {})
        nominal_beam = wc.pop("nominal_beam_stiffness", PullOffWorldConfig.beam_stiffness)
        wc.setdefault("beam_stiffness", parts.draw("beam_stiffness", nominal_beam))
        cfg = PullOffWorldConfig(**wc)
        world = PullOffWorld(cfg)
        world.truth.update(parts.truth())
        world.nominal_beam_stiffness = nominal_beam
        _stage_imperfections(parts, world.stage, "stage", screw=True)
        _stage_imperfections(parts, world.fine, "fine_stage", screw=False)
        world.truth.update(parts.truth())
        return world

    @classmethod
    def _pull_off(cls, world, host, parts):
        cfg = world.cfg
        lkg = serve_serial(KeyenceLKGSim(world), host)
        coarse = serve_tcp(PIGCSSim(world, world.stage, "C-863", reference_position=cfg.stage_start), host)
        fine = serve_tcp(PIGCSSim(world, world.fine, "E-709"), host)
        config = {
            "bench": {"name": "pull-off", "simulated": True},
            "instruments": {
                "beam_sensor": {"driver": "keyence-lkg3000", "url": lkg.url, "output": 1},
                "stage": {"driver": "pi-gcs2", "model": "C-863", "url": coarse.url},
                "fine_stage": {"driver": "pi-gcs2", "model": "E-709", "url": fine.url},
                "force": {"driver": "cantilever", "sensor": "beam_sensor",
                          "stiffness": world.nominal_beam_stiffness, "sign": 1.0,
                          "stiffness_std": SPREADS["beam_stiffness"] * world.nominal_beam_stiffness,
                          "calibration": "nominal stiffness (drawing, 3 % tolerance); calibrate-beam measures it"},
            },
            "roles": {"force": "force", "stage": "stage", "fine_stage": "fine_stage"},
            "sample": {"gripper": "sphere", "gripper_radius": cfg.sphere_radius,
                       "liquid": cfg.liquid, "volume": cfg.volume,
                       "theta_gripper_deg": cfg.theta_sphere_deg,
                       "theta_component_deg": cfg.theta_plane_deg,
                       "theta_gripper_receding_deg": cfg.theta_sphere_deg,
                       "theta_component_receding_deg": cfg.theta_plane_deg,
                       "theta_gripper_advancing_deg": cfg.theta_sphere_advancing_deg,
                       "theta_component_advancing_deg": cfg.theta_plane_advancing_deg},
            # a served bench answers on the wall clock from another process's threads: the
            # watchdog allows for a loaded machine's jitter
            "protocol": {"approach_start": cfg.contact_position + 0.45e-3,
                         "approach_limit": cfg.contact_position - 0.3e-3, "max_sample_gap": 0.5},
        }
        bench = cls(world, [lkg, coarse, fine], config)
        cls._pull_off_camera(bench, parts)
        return bench

    @classmethod
    def _pull_off_camera(cls, bench, parts) -> None:
        """The side camera on the pull-off bench (in-process), rendering the world's current
        meniscus; its pixel size is drawn off the nominal (recorded in the truth)."""
        from .pulloff_camera import PullOffCamera

        world, nominal = bench.world, 2e-6
        camera = PullOffCamera(world, parts.draw("pixel_size", nominal), nominal, seed=parts.seed + 7)
        world.camera = camera
        bench.in_process["camera"] = camera
        bench.config["instruments"]["camera"] = {"driver": "simulated-camera", "pixel_size": nominal,
                                                 "pixel_size_tolerance": SPREADS["pixel_size"],
                                                 "frame_size": [camera.height, camera.width]}
        bench.config["roles"]["camera"] = "camera"
        world.truth["pixel_size"] = camera.true_pixel_size
        world.truth["camera_frames"] = camera.frames
        world.truth.update(parts.truth())

    @classmethod
    def _afm(cls, host, parts, world_config=None):
        from .daq_sim import SimulatedVoltageInput
        from .humidity_sim import AlicatSim, BoxConfig, EnvironmentBox, HMT330Sim, PushPtyServer
        from .nano_world import NanoWorld, NanoWorldConfig

        box = EnvironmentBox(BoxConfig(volume=2.5e-6, rh_wet=0.96), seed=parts.seed + 5)
        cfg = NanoWorldConfig(seed=parts.seed, **(world_config or {}))
        world = NanoWorld(cfg, box)
        _stage_imperfections(parts, world.stage, "stage", screw=False)
        world.truth["parts"] = dict(parts.drawn)
        ai = SimulatedVoltageInput(world.channels(), name="daq")
        stage = serve_tcp(PIGCSSim(world, world.stage, "E-709"), host)
        hmt = serve_serial(HMT330Sim(box), host, baudrate=4800, poll=PushPtyServer.poll)
        dry = serve_serial(AlicatSim(box, "dry", "A"), host, baudrate=19200)
        wet = serve_serial(AlicatSim(box, "wet", "B"), host, baudrate=19200)
        relay = serve_serial(_supply_relay(box), host, baudrate=RELAY_BAUD)
        slpm = 1e-3 / 60.0
        config = {
            "bench": {"name": "afm", "simulated": True},
            "instruments": {
                "daq": {"driver": "simulated-ai", "channels": "diff,sum"},
                "stage": {"driver": "pi-gcs2", "model": "E-709", "url": stage.url},
                "lever": {"driver": "optical-lever", "input": "daq", "diff_channel": 0, "sum_channel": 1,
                          "sensitivity": cfg.sensitivity_nominal, "stiffness": cfg.k_nominal,
                          "sum_reference": cfg.sum_reference},
                "hygrometer": {"driver": "vaisala-hmt330", "url": hmt.url},
                "dry_mfc": {"driver": "alicat-mc", "url": dry.url, "unit_id": "A", "full_scale": slpm,
                            "supply_valve": "gas_valve"},
                "wet_mfc": {"driver": "alicat-mc", "url": wet.url, "unit_id": "B", "full_scale": slpm,
                            "supply_valve": "gas_valve"},
                "gas_valve": {"driver": "numato-relay", "url": relay.url, "channel": 0},
            },
            "roles": {"stage": "stage", "lever": "lever", "daq": "daq", "hygrometer": "hygrometer",
                      "dry_mfc": "dry_mfc", "wet_mfc": "wet_mfc", "gas_valve": "gas_valve"},
            # the tip is the "gripper" and the mica the "component" of the [sample] table
            # the contact's stiffness as an operator would estimate it (Hertz, to within 25 %)
            "sample": {"name": "AFM tip on mica", "gripper": "sphere", "gripper_radius": cfg.tip_radius,
                       "contact_stiffness": cfg.contact_stiffness,
                       "contact_stiffness_std": 0.25 * cfg.contact_stiffness,
                       "liquid": cfg.liquid, "theta_gripper_deg": cfg.theta_tip_deg,
                       "theta_component_deg": cfg.theta_substrate_deg,
                       **({"gripper": "ellipse", "gripper_radius": world.apex_radius,
                           "gripper_semi_axis_radial": world.semi_a, "gripper_semi_axis_axial": world.semi_c}
                          if cfg.tip_shape == "ellipse" else {})},
            # a 2.5 mL box at 1 SLPM settles in 0.15 s: the simulated bench waits less than a real one
            "protocol": {"approach_start": cfg.stage_start, "approach_limit": cfg.contact_position + 0.3e-6,
                         "wet_line_humidity": 0.97, "stable_time": 0.4, "settle": 0.05,
                         "humidity_timeout": 20.0},
        }
        world.truth.update({"box": {"volume": box.cfg.volume, "rh_wet": box.cfg.rh_wet, "rh_dry": box.cfg.rh_dry},
                            "seed": parts.seed})
        bench = cls(_AfmWorld(world, box), [stage, hmt, dry, wet, relay], config, {"daq": ai})
        return bench

    @classmethod
    def _camera(cls, parts):
        from .camera_sim import SimulatedCamera

        cam = SimulatedCamera(pixel_size=parts.draw("pixel_size", 2e-6))
        world = _CameraWorld(cam)
        config = {"bench": {"name": "camera", "simulated": True},
                  "instruments": {"camera": {"driver": "simulated-camera"}},
                  "roles": {"camera": "camera"}}
        bench = cls(world, [], config, {"camera": cam})
        world.truth = {"pixel_size": cam.true_pixel_size, **parts.truth()}
        return bench

    @classmethod
    def _lateral(cls, host, parts, dry: bool, world_config=None):
        from .daq_sim import SimulatedVoltageInput
        from .lateral_world import LateralWorld, LateralWorldConfig

        k_nominal = LateralWorldConfig.shuttle_stiffness
        k_true = parts.draw("shuttle_stiffness", k_nominal)
        wc = dict(world_config or {})         # pad_radius, gap, ... (LateralWorldConfig's fields)
        if dry:
            wc["liquid"] = None
        world = LateralWorld(LateralWorldConfig(**{**wc, "shuttle_stiffness": k_true}))
        rng = np.random.default_rng(parts.seed + 1)
        scale = 0.3e-3                        # LC-2440 analog output, 0.3 mm/V (+-3 mm on +-10 V)
        scale_x = parts.draw("shuttle_sensor_scale", scale, "lc2440_scale")
        scale_e = parts.draw("shift_sensor_scale", scale, "lc2440_scale")
        noise = 0.1e-6 / scale                # 0.2 um resolution
        from .daq_sim import Drift

        drift_x = Drift(parts.draw_about_zero("shuttle_sensor_drift_rate", LC_DRIFT_RATE), LC_DRIFT_WALK, rng)
        drift_e = Drift(parts.draw_about_zero("shift_sensor_drift_rate", LC_DRIFT_RATE), LC_DRIFT_WALK, rng)
        ai = SimulatedVoltageInput({
            "x": lambda t: (world.sample(t, "x") + drift_x(t)) / scale_x + rng.normal(0.0, noise, len(t)),
            "e": lambda t: (world.sample(t, "e") + drift_e(t)) / scale_e + rng.normal(0.0, noise, len(t)),
        }, name="daq")
        _stage_imperfections(parts, world.stage, "shift_stage", screw=True)
        world.truth.update(parts.truth())
        stage = serve_tcp(PIGCSSim(world, world.stage, "C-863", reference_position=world.cfg.stage_origin), host)
        cfg = world.cfg
        config = {
            "bench": {"name": "lateral-dry" if dry else "lateral", "simulated": True},
            "instruments": {
                "daq": {"driver": "simulated-ai", "channels": "x,e"},
                "shift_stage": {"driver": "pi-gcs2", "model": "C-863", "url": stage.url},
                "shuttle_sensor": {"driver": "lc-2440", "input": "daq", "channel": 0, "scale": scale,
                                   "scale_std": SPREADS["lc2440_scale"] * scale},
                "shift_sensor": {"driver": "lc-2440", "input": "daq", "channel": 1, "scale": scale,
                                   "scale_std": SPREADS["lc2440_scale"] * scale},
            },
            "roles": {"daq": "daq", "stage": "shift_stage", "shuttle": "shuttle_sensor", "shift": "shift_sensor"},
            "sample": {"pad_radius": cfg.pad_radius, "gap": cfg.gap, "liquid": cfg.liquid or "",
                       "shuttle_mass": cfg.shuttle_mass, "shuttle_stiffness": k_nominal,
                       "shuttle_stiffness_std": SPREADS["shuttle_stiffness"] * k_nominal},
            "protocol": {"origin": cfg.stage_origin},
        }
        return cls(world, [stage], config, {"daq": ai})

    @classmethod
    def _acoustic(cls, parts, host: str | None = "127.0.0.1"):
        from .acoustic_world import AcousticWorld, AcousticWorldConfig, SphereCamera
        from .daq_sim import SimulatedVoltageInput
        from .kinematics import Axis
        from .newport_sim import NewportSMC100Sim
        from .scpi_sim import Agilent33220ASim

        axis = Axis(0.0, 5e-3, 1.0, 0.0, 12e-3, referenced=False)     # TRA12CC-like, 12 mm travel
        cfg = AcousticWorldConfig()
        gen = Agilent33220ASim()
        world = AcousticWorld(cfg, axis, seed=parts.seed, generator=gen)
        plumb = 4e-3
        world.base_sensor_zero = plumb + world.base_offset         # the LC-2440 mounted mid-range there
        smc = serve_serial(NewportSMC100Sim(axis), host, baudrate=57600)      # the SMC100's factory rate
        fgen = serve_tcp(gen, host)
        nominal_pixel = 25e-6
        camera = SphereCamera(world, nominal_pixel, parts.draw("pixel_size", nominal_pixel))
        ai = SimulatedVoltageInput({"mic": world.microphone_volts, "base": world.base_sensor_volts}, name="daq")
        world.truth["parts"].update(parts.drawn)
        config = {
            "bench": {"name": "acoustic", "simulated": True},
            "instruments": {
                "stage": {"driver": "newport-smc100", "url": smc.url,
                          "address": 1},
                "camera": {"driver": "simulated-camera", "pixel_size": nominal_pixel,
                           "pixel_size_tolerance": SPREADS["pixel_size"],
                           "frame_size": [camera.height, camera.width]},
                "daq": {"driver": "simulated-ai", "channels": "mic,base"},
                "fgen": {"driver": "agilent-33220a", "url": fgen.url},
                "microphone": {"driver": "microphone", "input": "daq", "channel": 0,
                               "sensitivity": cfg.mic_sensitivity, "gain": cfg.mic_gain,
                               "model": "Bruel & Kjaer Type 4138 (1/8 in, pressure field)",
                               "certificate": "calibration chart, 1.00 mV/Pa (simulated)"},
                "lc2440": {"driver": "lc-2440", "input": "daq", "channel": 1,
                                "scale": cfg.base_sensor_scale},
            },
            "roles": {"stage": "stage", "camera": "camera", "daq": "daq", "generator": "fgen",
                      "microphone": "microphone", "base_sensor": "lc2440"},
            "sample": {"sphere_radius": cfg.sphere_radius, "sphere_density": cfg.sphere_density,
                       "sphere_sound_speed": 5055.3, "wire_diameter": cfg.wire_diameter,
                       "wire_density": cfg.wire_density, "wire_length": cfg.wire_length,
                       "frequency": cfg.frequency, "reflector_distance": cfg.reflector_distance,
                       "mode": cfg.mode, "air_density": cfg.air_density, "sound_speed": cfg.sound_speed},
            "protocol": {"start": 0.0, "stop": 9.6e-3, "plumb_position": plumb, "velocity": 20e-3,
                         "microphone_rate": 10e3, "drive_frequency": cfg.frequency,
                         "drive_amplitude": cfg.nominal_drive_vpp, "pressure": world.P0},
        }
        return cls(world, [smc, fgen], config, {"camera": camera, "daq": ai})

    @classmethod
    def _capillary_rise(cls, host, parts, world_config=None):
        from .rise_camera import RiseCamera
        from .rise_world import RiseWorld, RiseWorldConfig, _draw

        world = RiseWorld(RiseWorldConfig(**(world_config or {})), parts)
        _stage_imperfections(parts, world.stage, "tube_stage", screw=True)
        nominal_pixel, nominal_period = 40e-6, 2e-3
        camera = RiseCamera(world, parts.draw("pixel_size", nominal_pixel), nominal_pixel,
                            _draw(parts, "frame_period", nominal_period, 5e-5))
        stage = serve_tcp(PIGCSSim(world, world.stage, "C-863", reference_position=world.cfg.stage_start), host)
        cfg = world.cfg
        config = {
            "bench": {"name": "capillary-rise", "simulated": True},
            "instruments": {
                "camera": {"driver": "simulated-camera", "pixel_size": nominal_pixel,
                           "pixel_size_tolerance": SPREADS["pixel_size"],
                           "frame_size": [camera.height, camera.width]},
                "tube_stage": {"driver": "pi-gcs2", "model": "C-863", "url": stage.url},
            },
            "roles": {"camera": "camera", "stage": "tube_stage"},
            "sample": {"name": "capillary rise, Lambert 2010 fig. 6.48 tube", "liquid": cfg.liquid,
                       "tube_radius": cfg.tube_radius, "tube": "borosilicate glass capillary, 1.138 mm bore",
                       "temperature": cfg.temperature},
            "protocol": {"approach_start": cfg.bath_offset + 0.25e-3, "approach_limit": cfg.bath_offset - 0.5e-3,
                         "max_sample_gap": 0.3},
        }
        world.camera = camera
        world.truth.update(parts.truth())
        world.truth["pixel_size"] = camera.true_pixel_size
        world.truth["frame_period"] = camera.period
        return cls(world, [stage], config, {"camera": camera})

    @classmethod
    def _shock(cls, host, parts, name, world_config=None):
        from .daq_sim import SimulatedVoltageInput
        from .kinematics import Axis
        from .shock_world import ShockWorld, ShockWorldConfig

        cfg = ShockWorldConfig(**(world_config or {}))
        start_z, start_x = cfg.contact_z - 80e-6, cfg.contact_x - 80e-6      # clear of the pivot
        # referenced before the absorber was mounted: a reference move now would run into the
        # pivot (the simulated FRF sweeps the axis for 0.2 s)
        axis_z = Axis(start_z, 1e-3, 1.0, 0.0, 25e-3, referenced=True)
        axis_x = Axis(start_x, 1e-3, 1.0, 0.0, 25e-3, referenced=True)
        world = ShockWorld(cfg, axis_z, axis_x, seed=parts.seed)
        ai = SimulatedVoltageInput({"z": world.volts_z, "x": world.volts_x}, name="daq")
        sz = serve_tcp(PIGCSSim(world, axis_z, "C-863", reference_position=start_z), host)
        sx = serve_tcp(PIGCSSim(world, axis_x, "C-863", reference_position=start_x), host)
        config = {
            "bench": {"name": name, "simulated": True},
            "instruments": {
                "daq": {"driver": "simulated-ai", "channels": "z,x"},
                "stage_z": {"driver": "pi-gcs2", "model": "C-863", "url": sz.url},
                "stage_x": {"driver": "pi-gcs2", "model": "C-863", "url": sx.url},
                "laser_z": {"driver": "lc-2440", "input": "daq", "channel": 0, "scale": cfg.scale},
                "laser_x": {"driver": "lc-2440", "input": "daq", "channel": 1, "scale": cfg.scale},
            },
            "roles": {"daq": "daq", "sensor_z": "laser_z", "sensor_x": "laser_x"},
            "sample": {"name": "watch shock absorber (simulated), pivot on a two-axis flexure"},
        }
        if name == "shock":
            config["roles"].update({"stage_z": "stage_z", "stage_x": "stage_x"})
            config["protocol"] = {"start_z": start_z, "start_x": start_x, "max_sample_gap": 0.5,
                                  "stiffness_z": cfg.k_z, "stiffness_x": cfg.k_x}
        return cls(world, [sz, sx], config, {"daq": ai})

    @classmethod
    def _gripper(cls, name, host, parts):
        """Gripper characterization (Lambert 2010, sec. 6.2.4): simulators.gripper_world."""
        from .gripper_world import FeedingWorld, GripperCamera, HysteresisWorld

        nominal_pixel = 2e-6
        pixel = parts.draw("pixel_size", nominal_pixel)
        if name == "contact-angle-hysteresis":
            world = HysteresisWorld(parts.seed)
            camera = GripperCamera(world, pixel, nominal_pixel, 400, 300, 220.0)
            # the world is quasi-static: the simulated bench moves 20 x faster than a real one
            protocol = {"start": world.substrate + 150e-6, "speed": 100e-6, "advance_travel": 50e-6,
                        "recede_travel": 80e-6, "settle": 0.05}
            liquid = "water"
        else:
            world = FeedingWorld(parts.seed)
            camera = GripperCamera(world, pixel, nominal_pixel, 360, 240, 80.0)
            # a real dip runs at tens of um/s; the simulated bench dips at 2 mm/s (the world's law
            # takes the speed into account) so a run takes seconds
            protocol = {"start": world.start, "surface": world.surface, "immersion": 1.1e-3,
                        "immersion_speed": 2e-3, "dwell": 0.05, "settle": 0.05, "dips": 3}
            liquid = "L23"
        stage = serve_tcp(PIGCSSim(world, world.stage, "C-863", reference_position=world.stage.position(0.0)), host)
        config = {
            "bench": {"name": name, "simulated": True},
            "instruments": {
                "camera": {"driver": "simulated-camera", "pixel_size": nominal_pixel,
                           "pixel_size_tolerance": SPREADS["pixel_size"],
                           "frame_size": [camera.height, camera.width]},
                "gripper_stage": {"driver": "pi-gcs2", "model": "C-863", "url": stage.url},
            },
            "roles": {"camera": "camera", "stage": "gripper_stage"},
            "sample": {"name": "stainless-steel gripper, Lambert 2010 sec. 6.2.4", "gripper": "H",
                       "gripper_radius": 0.25e-3, "liquid": liquid},
            "protocol": protocol,
        }
        world.camera = camera
        world.truth.update(parts.truth())
        world.truth["pixel_size"] = camera.true_pixel_size
        return cls(world, [stage], config, {"camera": camera})

    @classmethod
    def _harmonic(cls, host, parts):
        from .daq_sim import SimulatedVoltageInput
        from .harmonic_world import HarmonicWorld, HarmonicWorldConfig
        from .scpi_sim import Agilent33220ASim

        gen = Agilent33220ASim()
        world = HarmonicWorld(HarmonicWorldConfig(), gen)
        rng = np.random.default_rng(parts.seed + 2)
        holder = {}
        lkg_volts_per_m = 1e4                      # LK-G analog output, 10 V/mm (assumed scaling)
        lkg_drift = _lkg_drift(parts, rng)
        ai = SimulatedVoltageInput({
            "disp": lambda t: (world.stroke(t) - world.cfg.mean_stroke + lkg_drift(t)) * lkg_volts_per_m
            + rng.normal(0.0, 10e-9 * lkg_volts_per_m, len(t)),
            "force": _ft_s270_channel(parts, world.bottom_force, lambda: holder["ai"].rate or 1e3, rng),
        }, name="daq")
        holder["ai"] = ai
        server = serve_tcp(gen, host)
        cfg = world.cfg
        config = {
            "bench": {"name": "harmonic", "simulated": True},
            "instruments": {
                "daq": {"driver": "simulated-ai", "channels": "disp,force"},
                "fgen": {"driver": "agilent-33220a", "url": server.url},
                "piezo": {"driver": "piezo", "generator": "fgen", "gain": cfg.amp_gain, "v_min": -20.0,
                          "v_max": 120.0, "current_limit": 50e-3, "stroke_per_volt": cfg.stroke_per_volt,
                          "max_stroke": 15e-6, "capacitance": 1.5e-6},
                "displacement": {"driver": "analog-displacement", "input": "daq", "channel": 0,
                                 "scale": 1.0 / lkg_volts_per_m, "offset": 0.0},
                "force": {"driver": "ft-s270", "input": "daq", "channel": 1, "sensitivity": 2.5e3,
                          "zero": 2.5, "certificate": "simulated, 2.5 mV/uN"},
            },
            "roles": {"daq": "daq", "piezo": "piezo", "displacement": "displacement", "force": "force"},
            "sample": {"pad_radius": cfg.pad_radius, "gap": cfg.gap, "volume": world.volume,
                       "liquid": cfg.liquid},
        }
        from . import render as synth
        from .camera_sim import SimulatedCamera
        from .harmonic_world import camera_profile

        nominal_pixel = 2e-6
        pixel = parts.draw("pixel_size", nominal_pixel)
        scene = synth.Scene(gap=cfg.gap / pixel, pad_half_width=cfg.pad_radius / pixel, blur=1.5, noise=0.01,
                            profile=camera_profile(world, pixel))
        camera = SimulatedCamera(scene, pixel_size=pixel)
        camera.pixel_size = nominal_pixel         # the lens's nominal scale, not calibrated
        config["instruments"]["camera"] = {"driver": "simulated-camera", "pixel_size": nominal_pixel,
                                           "pixel_size_tolerance": SPREADS["pixel_size"]}
        config["roles"]["camera"] = "camera"
        world.camera = camera
        bench = cls(world, [server], config, {"daq": ai, "camera": camera})
        world.truth["camera_contact_angle"] = scene.profile[2]["theta_top"]
        world.truth.update(parts.truth())
        return bench

    @classmethod
    def _force_sensor(cls, parts):
        from .daq_sim import SimulatedVoltageInput
        from .sensor_world import ForceProbeWorld

        world = ForceProbeWorld()
        rng = np.random.default_rng(parts.seed + 6)
        holder = {}
        ai = SimulatedVoltageInput({"force": _ft_s270_channel(parts, world.force,
                                                              lambda: holder["ai"].rate or 1e3, rng)}, name="daq")
        holder["ai"] = ai
        config = {"bench": {"name": "force-sensor", "simulated": True},
                  "instruments": {"daq": {"driver": "simulated-ai", "channels": "force"},
                                  "force": {"driver": "ft-s270", "input": "daq", "channel": 0,
                                            "sensitivity": 2.5e3, "zero": 2.5,
                                            "certificate": "simulated, 2.5 mV/uN"}},
                  "roles": {"daq": "daq", "force": "force"}}
        world.truth.update(parts.truth())
        return cls(world, [], config, {"daq": ai})

    @classmethod
    def _stream(cls, world, host):

        from .daq_sim import SimulatedVoltageInput, force_sensor_channel, sine_channel

        rng = world.rng
        holder = {}

        def force_at(t):
            world.advance()
            return np.full(len(t), world.bridge_force(world.gap()) if world.bridged else 0.0)

        ai = SimulatedVoltageInput({
            "ai0": sine_channel(10.0, 1.0, 1e-3, rng),
            "ai1": force_sensor_channel(force_at, 2.5e3, 2.5, lambda: holder["ai"].rate or 1000.0, rng),
        }, name="daq")
        holder["ai"] = ai
        lkg = serve_serial(KeyenceLKGSim(world), host)
        config = {"bench": {"name": "stream", "simulated": True},
                  "instruments": {"daq": {"driver": "simulated-ai", "channels": "ai0,ai1"},
                                  "lkg": {"driver": "keyence-lkg3000", "url": lkg.url},
                                  "force": {"driver": "ft-s270", "input": "daq", "channel": 1,
                                            "sensitivity": 2.5e3, "zero": 2.5,
                                            "certificate": "simulated, 2.5 mV/uN"}},
                  "roles": {"daq": "daq", "force": "force", "displacement": "lkg"}}
        return cls(world, [lkg], config, {"daq": ai})

    @classmethod
    def _single(cls, world, name, listen, host):
        from .pi_gcs1_sim import PIE816Sim
        from .scpi_sim import Agilent33220ASim, Dmm34461ASim

        port = 0
        if listen:
            from .server import parse_listen

            where = parse_listen(listen)
            if where != "pty":
                host, port = where
        serial_kind = name.startswith("keyence") or name == "pi-e816"
        if name in ("vaisala-hmt330", "alicat-mc", "numato-relay"):
            return cls._humidity_single(world, name, listen, host, port)
        if serial_kind:
            inst = (KeyenceLKGSim(world, variant=name.split("-")[1]) if name.startswith("keyence")
                    else PIE816Sim(world))
            server = PtyServer(inst) if not listen or listen == "pty" else TcpServer(inst, host, port)
            url = server.url if isinstance(server, PtyServer) else f"serial+socket://{server.host}:{server.port}"
            driver = {"driver": name if name.startswith("keyence") else "pi-gcs1", "url": url}
        else:
            if listen == "pty":
                raise ValueError(f"{name} is served over tcp")
            if name == "pi-c863":
                inst = PIGCSSim(world, world.stage, "C-863", reference_position=world.cfg.stage_start)
                driver = {"driver": "pi-gcs2", "model": "C-863"}
            elif name == "pi-e709":
                inst = PIGCSSim(world, world.fine, "E-709")
                driver = {"driver": "pi-gcs2", "model": "E-709"}
            elif name == "agilent-33220a":
                inst = Agilent33220ASim()
                driver = {"driver": "agilent-33220a"}
            else:
                inst = Dmm34461ASim()
                driver = {"driver": "scpi-dmm"}
            server = TcpServer(inst, host, port)
            driver["url"] = server.url
            if name in ("agilent-33220a", "keysight-34461a"):
                driver["visa"] = f"TCPIP0::{server.host}::{server.port}::SOCKET"
        config = {"bench": {"name": name, "simulated": True}, "instruments": {name: driver}}
        bench = cls(world, [server], config)
        bench.instrument = inst
        return bench


    @classmethod
    def _humidity_single(cls, world, name, listen, host, port):
        """One humidity instrument (or the supply valve's relay module) on its own box
        (simulators/humidity_sim.py, simulators/relay_sim.py); the box is the
        bench's world (``bench.world.box``), the instrument ``bench.instrument``."""
        from .humidity_sim import ALICAT_BAUD, AlicatSim, BoxConfig, EnvironmentBox, HMT330Sim

        box = EnvironmentBox(BoxConfig())
        if name == "vaisala-hmt330":
            inst = HMT330Sim(box)
            driver = {"driver": "vaisala-hmt330"}
        elif name == "numato-relay":
            inst = _supply_relay(box)
            driver = {"driver": "numato-relay", "channel": 0}
        else:
            inst = AlicatSim(box, "wet", "A")
            driver = {"driver": "alicat-mc", "unit_id": "A", "full_scale": 1e-3 / 60.0}
        server = PtyServer(inst) if not listen or listen == "pty" else TcpServer(inst, host, port)
        if name in ("alicat-mc", "numato-relay") and isinstance(server, PtyServer):   # their usual rates
            baud = ALICAT_BAUD if name == "alicat-mc" else RELAY_BAUD
            server.url = server.url.replace("baudrate=115200", f"baudrate={baud}")
        driver["url"] = (server.url if isinstance(server, PtyServer)
                         else f"serial+socket://{server.host}:{server.port}")
        config = {"bench": {"name": name, "simulated": True}, "instruments": {name: driver}}
        bench = cls(_BoxWorld(box), [server], config)
        bench.instrument = inst
        return bench


def _supply_relay(box, relays: int = 4) -> NumatoRelaySim:
    """A Numato relay module whose relay 0 drives the normally-closed solenoid valve on the
    box's gas supply: released (as at power-up) the valve is closed and no gas flows."""
    box.set_supply(False)
    return NumatoRelaySim(relays, on_change=lambda relay, on: box.set_supply(on) if relay == 0 else None)


class _WorldLink:
    """The world of a served bench, as simulators.object_link serves it (``ACT``, ``*IDN?``)."""

    def __init__(self, bench):
        self.bench = bench

    def act(self, action: str, **params) -> None:
        self.bench.act(action, **params)

    def identity(self) -> dict:
        return {"instrument": "world", "kind": f"simulated {self.bench.config['bench']['name']} bench's world"}


class _BoxWorld:
    """A humidity box alone (for ``sim serve vaisala-hmt330`` / ``alicat-mc`` / ``numato-relay``)."""

    def __init__(self, box):
        self.box = box
        self.truth = {"box": {"volume": box.cfg.volume, "rh_start": box.cfg.rh_start}}

    def set_humidity(self, rh):
        self.box.set_humidity(rh)


#: FT-S270 zero drift (not published): an assumed 1 uN/K of the capacitive readout (0.05 % of
#: the 2 mN range per K) in a laboratory drifting by up to 2 K/h gives about 0.5 nN/s; the
#: random walk is of the same order over a run (1 nN/sqrt(s)). LK-G10 head: temperature
#: characteristic 0.01 % of F.S./K (Keyence LK-G3000 manual, specifications; F.S. +-1 mm),
#: i.e. 0.1 um/K -> about 0.05 nm/s, with a 0.05 nm/sqrt(s) walk.
FT_DRIFT_RATE, FT_DRIFT_WALK = 0.5e-9, 1e-9
LKG_DRIFT_RATE, LKG_DRIFT_WALK = 0.05e-9, 0.05e-9
#: LC-2440 (assumed like the LK-G: 0.01 % of F.S./K over its 6 mm span, 0.6 um/K): 0.3 nm/s
LC_DRIFT_RATE, LC_DRIFT_WALK = 0.3e-9, 0.3e-9


#: PI stages (kinematics.Axis): the M-126 on a C-863 is a DC motor with a gearhead and a
#: leadscrew, its encoder on the motor shaft: a backlash of a few um between encoder and
#: platform (2 um nominal, assumed; not found in public material) and a servo lag of about
#: 5 ms (a position loop of some 30 Hz bandwidth, assumed). The P-528 on an E-709 is a piezo
#: flexure stage measured on the platform by capacitive sensors: no backlash, a 1 ms lag
#: (assumed). Drawn per seed (physics_parts SPREADS) and recorded in the truth.
SCREW_BACKLASH, SCREW_LAG, PIEZO_LAG = 2e-6, 5e-3, 1e-3


def _stage_imperfections(parts, axis, name: str, screw: bool) -> None:
    axis.lag = parts.draw(f"{name}_lag", SCREW_LAG if screw else PIEZO_LAG, "servo_lag")
    axis.backlash = parts.draw(f"{name}_backlash", SCREW_BACKLASH, "stage_backlash") if screw else 0.0


def _ft_s270_channel(parts, world_force, rate_hint, rng):
    """The FT-S270 on the simulated input with its drawn parts (the same draws for the same
    seed on every bench: sensitivity, resonance, damping ratio, drift rate)."""
    from .daq_sim import Drift, force_sensor_channel

    sensitivity = parts.draw("ft_sensitivity", 2.5e3)            # V/N, certificate 2.5 mV/uN
    resonance = parts.draw("ft_resonance", 6400.0)
    zeta = parts.draw("ft_damping_ratio", 0.05)
    drift = Drift(parts.draw_about_zero("ft_drift_rate", FT_DRIFT_RATE), FT_DRIFT_WALK, rng)
    return force_sensor_channel(world_force, sensitivity, 2.5, rate_hint, rng, resonance=resonance,
                                damping_ratio=zeta, drift=drift)


def _lkg_drift(parts, rng):
    from .daq_sim import Drift

    return Drift(parts.draw_about_zero("lkg_drift_rate", LKG_DRIFT_RATE), LKG_DRIFT_WALK, rng)


class _CameraWorld:
    """The camera bench's world: what is in front of the camera."""

    def __init__(self, camera):
        self.camera = camera
        self.truth = {}

    def show_gauge(self):
        self.camera.set_view("gauge")

    def dry(self):
        self.camera.set_view("dry")

    def wet(self):
        self.camera.set_view("wet")


class _AfmWorld:
    """The afm bench's world: the tip and lever (NanoWorld) inside the box; operator actions
    go to the box (``set_humidity``)."""

    def __init__(self, nano, box):
        self.nano, self.box = nano, box
        self.truth = nano.truth

    def set_humidity(self, rh):
        self.box.set_humidity(rh)
