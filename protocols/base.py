"""What every protocol is: NAME, BENCH (its simulated bench), SETTINGS (the schema), ROLES
(role -> the capabilities it needs) and OPTIONAL_ROLES, STREAMS, ``run(ctx)``,
``analyze(run)`` and ``summary(result)``; ANALYSIS_SETTINGS (what a reanalysis may change) and
RECORD_SETTINGS; ``check_settings`` (the checks of the settings alone, made before any bench
starts); VIEWS (protocols/views.py) declares what the window,
the NeXus writer, the report and reanalysis show of it. Pauses call ``hold`` (stop the
actuators where they are), ``idle`` (keep recording) and ``resume``."""
from __future__ import annotations

import dataclasses

from capillab import clock

from .views import LivePlot, Views

__all__ = ["LivePlot", "Protocol", "Views", "camera_frame_size"]


class Protocol:
    NAME = ""
    BENCH = ""
    SETTINGS: dict = {}
    ROLES: dict[str, tuple[type, ...]] = {}
    OPTIONAL_ROLES: dict[str, tuple[type, ...]] = {}
    STREAMS: dict[str, str] = {}
    SOURCES: dict[str, str] = {}          # stream -> the role whose instrument delivers it
    #: what the window, the NeXus writer, the report and reanalysis show (protocols/views.py)
    VIEWS: Views = Views()
    #: the settings that are parameters of the protocol's analysis (detection thresholds,
    #: calibration constants, fit options, uncertainty inputs): ``capillab analyze --set`` may
    #: change them. Every other setting is an acquisition setting, how the bench was driven,
    #: which no reanalysis can change (daq/batch.py refuses it).
    ANALYSIS_SETTINGS: frozenset[str] = frozenset()
    #: acquisition settings that the analysis reads as the record of how the run went (the
    #: readings averaged per point, the stage's blind travel): it uses the recorded value, and a
    #: reanalysis cannot change them either
    RECORD_SETTINGS: frozenset[str] = frozenset()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        # a protocol written before Views declares its NeXus default plot as NEXUS_PLOT alone:
        # it keeps that plot
        legacy = cls.__dict__.get("NEXUS_PLOT")
        if legacy is not None and "VIEWS" not in cls.__dict__:
            cls.VIEWS = dataclasses.replace(cls.VIEWS, nexus_plot=tuple(legacy))
        # a declared analysis setting the schema lacks is a typing slip: refused at import
        unknown = sorted((cls.ANALYSIS_SETTINGS | cls.RECORD_SETTINGS) - set(cls.SETTINGS))
        if unknown:
            raise TypeError(f"{cls.__name__}: ANALYSIS_SETTINGS/RECORD_SETTINGS name no setting: "
                            f"{', '.join(unknown)}")

    def __init__(self, settings: dict):
        self.s = settings

    @classmethod
    def check_settings(cls, settings: dict) -> list[str]:
        """The problems of the settings alone, one line each naming its key
        (``settings.frequencies: ...``); no bench is needed. The session calls it before the
        simulated bench starts (with the defaults, the config file and ``--set``) and again
        with the bench's ``[protocol]`` table merged in. A value still None (the bench gives
        it) is not checked. It reads no setting that a simulated bench's ``[protocol]`` table
        supplies (tests/test_settings_checks.py): those are checked once the bench is known, in
        the constructor."""
        return []

    def streams(self) -> dict:
        return dict(self.STREAMS)

    def images(self, bench_config: dict) -> dict | None:
        return None

    def plan(self) -> list[float] | None:
        """Expected seconds of each step the protocol reports through ``ctx.progress``, from its
        settings (daq/progress.py turns it into the time left). None: no plan."""
        return None

    def planned_frames(self) -> int | None:
        """Camera frames the run will record, from its settings (the run file's size estimate,
        daq/disk.py); None: not known."""
        return None

    def hold(self, ctx) -> None:
        return None

    def idle(self, ctx) -> None:
        clock.sleep(0.02)

    def resume(self, ctx) -> None:
        return None

    def run(self, ctx) -> None:
        raise NotImplementedError

    @staticmethod
    def analyze(run) -> dict:
        raise NotImplementedError

    @staticmethod
    def summary(result: dict) -> str:
        return ""


def camera_frame_size(bench_config: dict, why: str) -> dict:
    """``{"camera": (height, width)}`` for ``Protocol.images``: the ``frame_size`` of the
    instrument in the bench's ``camera`` role; missing, a ConfigError naming the key and ``why``."""
    from capillab.daq.errors import ConfigError

    name = (bench_config.get("roles") or {}).get("camera", "camera")
    size = (bench_config.get("instruments") or {}).get(name, {}).get("frame_size")
    if not size:
        raise ConfigError(f"instruments.{name}.frame_size: {why}")
    return {"camera": tuple(int(v) for v in size)}
