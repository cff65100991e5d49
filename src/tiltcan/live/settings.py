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
    reconnect_max_s: float = setting(
        1.0, unit="s", min=0.01, max=600.0,
        doc="longest retry delay (exponential backoff); bounds how long outputs stay off after the link returns",
    )
    overrun_ms: float = setting(
        5.0, unit="ms", min=0.1, max=1000.0,
        doc="a tick starting this late after its deadline counts as an overrun (DiagLoopOverrun)",
    )
    pre_drain_ms: float = setting(
        1.0, unit="ms", min=0.0, max=5.0,
        doc="also read the received frames this long before each output deadline, so the tick waits only for "
            "the last ones: half the output jitter for one more (short) wake-up per tick (0 = off)",
    )
    status_interval_s: float = setting(1.0, unit="s", min=0.1, max=3600.0, doc="how often STATUS= (sd_notify) is updated")
    error_log_interval_s: float = setting(
        10.0, unit="s", min=0.0, max=3600.0,
        doc="unexpected errors in the loop are logged at most once per this interval per kind (all are counted)",
    )
    fatal_after_s: float = setting(
        10.0, unit="s", min=0.1, max=3600.0,
        doc="exit non-zero (systemd restarts the service) when every loop turn has failed for this long",
    )
