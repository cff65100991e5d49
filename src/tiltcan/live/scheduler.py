"""Fixed-rate scheduling on absolute deadlines.

The pipeline owns the per-message output schedule (``next_due()`` / ``tick(now)``);
the scheduler sleeps on the monotonic clock until the earliest deadline, runs the
tick, and counts late ticks. It never sleeps a period: it waits until an absolute
deadline, so lateness in one tick never shifts the ones after it, and a
tick that runs late by several periods sends each message once (the pipeline's
contract), so nothing is bunched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Protocol

import can

from tiltcan.live.clock import Clock


class Schedule(Protocol):
    """What the scheduler drives; :class:`tiltcan.pipeline.Pipeline` satisfies it."""

    def next_due(self) -> float: ...

    def tick_iter(self, now: float) -> Iterable[can.Message]: ...

    def note_overrun(self) -> None: ...


@dataclass
class TickStats:
    """Tick timing since the last :meth:`Scheduler.take_stats` (for STATUS= and logs)."""

    ticks: int = 0
    overruns: int = 0
    max_late_s: float = 0.0


class Scheduler:
    """Runs ``schedule.tick`` at its absolute deadlines on ``clock``.

    ``late_s``: a tick that starts more than this after its deadline is an overrun
    (``schedule.note_overrun()``, shown as ``DiagLoopOverrun``). The first tick
    anchors the schedule and is never counted late.
    """

    def __init__(self, schedule: Schedule, clock: Clock, late_s: float, drain_s: float = 0.0) -> None:
        self.schedule = schedule
        self.clock = clock
        self.late_s = late_s
        self.drain_s = drain_s  # also drain this long before a deadline (0: at deadlines only)
        self.started = False
        self.now = -math.inf  # this wake-up's clock read (the drain and the tick use it)
        self.late: list[float] | None = None  # each tick's lateness is appended here when set
        # Set by the drain when the input floods: then also drain every busy_s before the
        # pre-drain, so the kernel's receive buffer never fills between two reads.
        self.busy = False
        self.busy_s = 0.002
        self.total_ticks = 0
        self.total_overruns = 0
        self.ticked = False  # the last step ran a tick (its frames are the schedule's tick_iter's)
        self._stats = TickStats()

    def next_deadline(self) -> float:
        """The monotonic time of the next tick (now, before the first one)."""
        if not self.started:
            return -math.inf
        due = self.schedule.next_due()
        return due if math.isfinite(due) else -math.inf

    def poll(self, now: float) -> Iterable[can.Message] | None:
        """Tick if the deadline has come at ``now``: the frames to send, else None."""
        due = self.next_deadline()
        if now < due:
            return None
        out = self.schedule.tick_iter(now)
        self.ticked = True
        late = now - due if self.started else 0.0
        self.started = True
        self.total_ticks += 1
        stats = self._stats
        stats.ticks += 1
        if self.late is not None:
            self.late.append(late)
        if late > stats.max_late_s:
            stats.max_late_s = late
        if late > self.late_s:
            self.schedule.note_overrun()
            self.total_overruns += 1
            stats.overruns += 1
        return out

    def step(self, drain: Callable[[], None] | None = None) -> Iterable[can.Message]:
        """One turn: sleep until the next absolute deadline (``clock.sleep_until``),
        run ``drain`` (the daemon handles the frames received meanwhile, so the tick
        sees every frame stamped up to now), then tick. Returns the frames the tick
        produced (none if the clock was not yet at the deadline).

        With ``drain_s`` > 0, a wait longer than twice that also drains ``drain_s``
        before the deadline, so the frames left to handle at the deadline (which
        delay the tick) are those of about ``drain_s`` only: ticks start on time
        whatever the gap since the last one, for one extra wake-up per long wait.

        The clock is read once per wake-up (``self.now``): the pre-drain decision uses
        the last wake-up's reading, which is never later than the true time.
        """
        clock = self.clock
        deadline = self.next_deadline()
        if not self.started:
            self.now = clock.monotonic()
        if drain is not None and self.drain_s > 0 and deadline - self.now > 2 * self.drain_s:
            target = deadline - self.drain_s
            while True:  # one pre-drain; every ``busy_s`` on the way while the input floods
                wake = min(target, self.now + self.busy_s) if self.busy else target
                clock.sleep_until(wake)
                self.now = clock.monotonic()
                drain()
                if wake >= target or self.now >= target:
                    break
        if self.now < deadline:
            clock.sleep_until(deadline)
            self.now = clock.monotonic()
        # one clock read per wake-up: the drain and the tick share it
        if drain is not None:
            drain()
        self.ticked = False  # poll sets it when the deadline had come
        out = self.poll(self.now)
        return out if out is not None else ()

    def take_stats(self) -> TickStats:
        """The stats since the last call, and reset them."""
        stats, self._stats = self._stats, TickStats()
        return stats
