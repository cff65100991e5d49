"""Output schedule: each output message at its own fixed cycle, on absolute due times."""

from __future__ import annotations

import math
from dataclasses import dataclass

STAGGER_S = 0.001  # messages start 1 ms apart so their frames do not all share an instant


@dataclass
class Slot:
    name: str
    period: float
    offset: float
    due: float = math.nan


class OutputSchedule:
    """Absolute due times ``t0 + offset + k * period``; never bunched.

    A caller late by several periods gets each message once, and the message's next
    due time is the first one after ``now`` (the skipped cycles are reported).
    """

    def __init__(self, periods: dict[str, float]) -> None:
        self.slots = [Slot(n, p, i * STAGGER_S) for i, (n, p) in enumerate(periods.items())]
        self.started: float | None = None
        self.skipped = 0
        self._next = math.inf  # earliest due time, kept current by every change

    def start(self, t0: float) -> None:
        if self.started is None:
            self.started = t0
            for slot in self.slots:
                slot.due = t0 + slot.offset
            self._next = min(slot.due for slot in self.slots)

    def set_periods(self, periods: dict[str, float]) -> None:
        """New cycle times; the next due time of each message is kept."""
        for slot in self.slots:
            slot.period = periods.get(slot.name, slot.period)

    def next_due(self) -> float:
        return self._next

    def take_due(self, now: float) -> list[tuple[float, str]]:
        """(due time, message) of every message due at or before ``now``, by time."""
        due = []
        for slot in self.slots:
            if slot.due <= now:
                due.append((slot.due, slot.name))
                slot.due += slot.period
                if slot.due <= now:  # late by more than a period: skip, don't bunch
                    missed = math.floor((now - slot.due) / slot.period) + 1
                    self.skipped += missed
                    slot.due += missed * slot.period
        due.sort()
        self._next = min(slot.due for slot in self.slots)
        return due
