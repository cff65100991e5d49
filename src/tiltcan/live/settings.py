"""Settings of the live loop (TOML tables ``[bus]`` and ``[daemon]``)."""

from dataclasses import dataclass

from tiltcan.schema import setting

LOG_LEVELS = ("debug", "info", "warning", "error")


@dataclass(frozen=True)
class BusSettings:
    interface: str = setting("socketcan", doc="python-can interface name (socketcan, virtual, ...)")
    channel: str = setting("can0", doc="CAN channel (interface name for socketcan)")


@dataclass(frozen=True)
class DaemonSettings:
    log_level: str = setting("info", choices=LOG_LEVELS, doc="log level on stderr")
    reconnect_min_s: float = setting(0.1, unit="s", min=0.01, max=60.0, doc="first retry delay after a bus fault")
    reconnect_max_s: float = setting(2.0, unit="s", min=0.01, max=600.0, doc="longest retry delay (exponential backoff)")
