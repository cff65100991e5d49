"""Output schedule: each output message at its own fixed cycle, on absolute due times."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Slot:
    """One output message: due at ``anchor + k * period`` (exact multiples, no drift)."""

    name: str
    period: float
    anchor: float = math.nan
    k: int = 0

    @property
    def due(self) -> float:
        return self.anchor + self.k * self.period


class OutputSchedule:
    """Absolute due times ``t0 + k * period``; never bunched.

    Every message starts at ``t0``, so messages whose cycles coincide are due at the
    same instant and one tick (one wake-up of the live loop) sends them back to back.
    Due times are computed as multiples of the period, not by repeated addition, so
    they do not drift over days of running. A caller late by several periods gets
    each message once, and its next due time is the first one after ``now`` (the
    skipped cycles are counted in ``skipped``).
    """

    def __init__(self, periods: dict[str, float], priority: dict[str, int] | None = None) -> None:
        self.slots = [Slot(n, p) for n, p in periods.items()]
        # Messages due together come out in this order (lowest first; then by name).
        self.priority = dict(priority or {})
        self.started: float | None = None
        self.skipped = 0
        self._next = math.inf  # earliest due time, kept current by every change

    def start(self, t0: float) -> None:
        if self.started is None:
            self.started = t0
            for slot in self.slots:
                slot.anchor, slot.k = t0, 0
            self._next = t0

    def set_periods(self, periods: dict[str, float]) -> None:
        """New cycle times; each message's next due time is kept and the new cycle starts there."""
        for slot in self.slots:
            period = periods.get(slot.name, slot.period)
            if period != slot.period and self.started is not None:
                slot.anchor, slot.k = slot.due, 0
            slot.period = period

    def next_due(self) -> float:
        return self._next

    def take_due(self, now: float) -> list[tuple[float, str]]:
        """(due time, message) of every message due at or before ``now``, by time, then priority."""
        if now < self._next:
            return []
        due = []
        earliest = math.inf
        for slot in self.slots:
            anchor, period = slot.anchor, slot.period
            t = anchor + slot.k * period  # slot.due, inlined: this runs at every tick
            if t <= now:
                due.append((t, slot.name))
                k = slot.k + 1
                t = anchor + k * period
                if t <= now:  # late by more than a period: skip, don't bunch
                    # the first k with anchor + k * period > now; the division can round
                    # either way, so settle it on the due times themselves
                    first = slot.k + 1
                    k = max(first, math.floor((now - anchor) / period) + 1)
                    while k > first and anchor + (k - 1) * period > now:
                        k -= 1
                    while anchor + k * period <= now:
                        k += 1
                    t = anchor + k * period
                    self.skipped += k - first
                slot.k = k
            if t < earliest:
                earliest = t
        if len(due) > 1:
            # by due time (to the microsecond: multiples of different periods can differ in
            # the last bit), then priority, so a frame never waits behind a less urgent one
            prio, t0 = self.priority, self.started or 0.0
            due.sort(key=lambda d: (round(d[0] - t0, 6), prio.get(d[1], 0), d[1]))
        self._next = earliest
        return due
