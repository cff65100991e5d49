"""Play recorded frames onto a bus at their own pace (tests, benchmarks, bench rigs).

Frames are sent at absolute deadlines ``start + (t - t_first) / speed`` on the
monotonic clock, so the replay keeps the log's timing without drift.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Iterable

import can

from tiltcan.live.clock import Clock, SystemClock


@dataclass
class ReplayResult:
    sent: int = 0
    failed: int = 0
    start_wall: float = 0.0   # wall-clock time at which the first frame was due
    start_mono: float = 0.0
    first_stamp: float = 0.0  # the first frame's own timestamp (log time)
    max_late_s: float = 0.0


def play(
    bus: can.BusABC,
    frames: Iterable[can.Message],
    clock: Clock | None = None,
    speed: float = 1.0,
    stop: threading.Event | None = None,
    lead_s: float = 0.0,
    stamp: bool = False,
    batch_s: float = 0.0,
) -> ReplayResult:
    """Send ``frames`` (sorted by timestamp) in real time; returns what happened.

    ``lead_s`` delays the first frame (time for a receiver to get going). ``stamp``
    sets each frame's timestamp to the wall-clock time it was due, as a kernel
    would stamp it on arrival; with python-can's virtual bus opened with
    ``preserve_timestamps=True`` the receiver then sees timestamps free of this
    sender's scheduling jitter (in one process, threads share the GIL).
    ``batch_s`` > 0 (with ``stamp``) wakes at most that often and sends every frame
    due by then, as a kernel delivers what it buffered: fewer wake-ups for a sender
    sharing a process with the receiver. Frames are never sent before they are due.
    """
    clock = clock or SystemClock()
    result = ReplayResult()
    t_first = None
    start = clock.monotonic() + lead_s
    result.start_mono = start
    result.start_wall = clock.wall() + lead_s
    last_wake = -float("inf")
    for msg in frames:
        if stop is not None and stop.is_set():
            break
        if t_first is None:
            t_first = msg.timestamp
            result.first_stamp = t_first
        due = start + (msg.timestamp - t_first) / speed
        if stamp:
            msg.timestamp = result.start_wall + (due - start)
        if due > clock.monotonic():
            clock.sleep_until(max(due, last_wake + batch_s))
            last_wake = clock.monotonic()
        late = clock.monotonic() - due
        if late > result.max_late_s:
            result.max_late_s = late
        try:
            bus.send(msg, timeout=0.0)
            result.sent += 1
        except can.CanError:
            result.failed += 1
    return result
