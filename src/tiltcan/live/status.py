"""The daemon's own counters and the one-line status (sd_notify ``STATUS=``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

# pipeline counters worth a place in the status line, when the pipeline has them
_PIPELINE_KEYS = ("e2e_errors", "frames_lost", "invalid_frames")


@dataclass
class LiveCounters:
    rx: int = 0            # input frames fed to the pipeline
    tx: int = 0            # output frames sent
    tx_dropped: int = 0    # transmit queue full
    tx_down: int = 0       # not sent: bus down
    ignored: int = 0       # frames not on an input ID (software-filtered interfaces)
    error_frames: int = 0
    error_classes: dict[str, int] = field(default_factory=dict)
    loop_errors: int = 0
    drain_limited: int = 0  # turns that left frames for the next one (a flood)
    reloads: int = 0
    reload_failures: int = 0
    rx_rate: float = 0.0
    tx_rate: float = 0.0
    _last: tuple[float, int, int] | None = None

    def roll(self, now: float) -> None:
        """Update the frame rates over the time since the last call."""
        if self._last is not None:
            t0, rx0, tx0 = self._last
            dt = now - t0
            if dt > 0:
                self.rx_rate = (self.rx - rx0) / dt
                self.tx_rate = (self.tx - tx0) / dt
        self._last = (now, self.rx, self.tx)


def _items(counters: Any) -> Mapping[str, Any]:
    if isinstance(counters, Mapping):
        return counters
    if dataclasses.is_dataclass(counters) and not isinstance(counters, type):
        return dataclasses.asdict(counters)
    return getattr(counters, "__dict__", {}) or {}


def status_name(status: Any) -> str:
    """``TiltStatus`` as its value-table name (OK, DEGRADED, INVALID, INIT)."""
    from tiltcan.wire.contract import TILT_STATUS

    for name, value in TILT_STATUS.items():
        if status == value and not isinstance(status, str):
            return name
    return getattr(status, "name", None) or str(status)


def status_line(daemon: Any) -> str:
    """E.g. ``OK, in 1500/s, shed 0 (0 total), cpu 9.5%, p99 late 0.42 ms, tx 310/s, bus up, overruns 0``."""
    c: LiveCounters = daemon.counters
    name = status_name(getattr(daemon.pipeline, "status", None))
    bus = "up" if daemon.bus.up and daemon.bus.down_since is None else f"down ({daemon.bus.last_fault})"
    load = getattr(daemon, "load", None)
    parts = [name, load.figures.text() if load is not None else f"rx {c.rx_rate:.0f}/s",
             f"tx {c.tx_rate:.0f}/s", f"bus {bus}", f"overruns {daemon.scheduler.total_overruns}"]
    if c.tx_dropped:
        parts.append(f"tx dropped {c.tx_dropped}")
    if c.error_frames:
        parts.append(f"error frames {c.error_frames}")
    if c.loop_errors:
        parts.append(f"loop errors {c.loop_errors}")
    try:
        pc = _items(daemon.pipeline.counters)
    except Exception:  # status must never take the loop down; the counters are optional
        pc = {}
    for key in _PIPELINE_KEYS:
        value = pc.get(key)
        if isinstance(value, (int, float)) and value:
            parts.append(f"{key} {value}")
    return ", ".join(parts)
