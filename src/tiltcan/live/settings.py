"""Settings of the live loop (TOML tables ``[bus]`` and ``[daemon]``)."""

from tiltcan.schema import setting, settings_dataclass

LOG_LEVELS = ("debug", "info", "warning", "error")


@settings_dataclass
class BusSettings:
    interface: str = setting("socketcan", doc="python-can interface name (socketcan, virtual, ...)")
    channel: str = setting("can0", doc="CAN channel (interface name for socketcan)")
    rcvbuf_bytes: int = setting(
        212992, unit="bytes", min=0, max=1000000,
        doc="SocketCAN receive buffer (SO_RCVBUF). The kernel doubles it and caps it at net.core.rmem_max "
            "(212992 by default; more needs that sysctl raised, as root): ~500 frames queued, 50 ms of a flood "
            "at a classic bus's full speed or 0.3 s of three 500 Hz sensors, so a late tick loses nothing, "
            "while a flood's excess is dropped by the kernel (counted in DiagFramesShed); 0 = the kernel's default",
    )


@settings_dataclass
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
    status_interval_s: float = setting(
        1.0, unit="s", min=0.1, max=3600.0,
        doc="how often the status line (frames in/s, shed, CPU %, p99 tick lateness) is logged and sent as STATUS= (sd_notify)",
    )
    max_frames_per_wakeup: int = setting(
        96, min=4, max=100000,
        doc="input frames handled per wake-up at most, and at most this over the number of input IDs of any one "
            "ID; older ones are shed (DiagFramesShed, TiltStatus DEGRADED): 6 ticks' worth of the 1,500 "
            "frames/s of three 500 Hz sensors (24 per ID: 5 ticks of one), so only a flood sheds, and the "
            "tick's work stays bounded under one",
    )
    error_log_interval_s: float = setting(
        10.0, unit="s", min=0.0, max=3600.0,
        doc="unexpected errors in the loop are logged at most once per this interval per kind (all are counted)",
    )
    fatal_after_s: float = setting(
        10.0, unit="s", min=0.1, max=3600.0,
        doc="exit non-zero (systemd restarts the service) when every loop turn has failed for this long",
    )
