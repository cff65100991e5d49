"""The live loop under load: what to shed when input outruns the CPU, and the load figures.

Shedding (:func:`keep_newest`): each wake-up handles at most ``budget`` received
frames, and at most ``budget // inputs`` of any one CAN ID, the newest ones; the
older ones are shed. So the work per wake-up is bounded whatever arrives, the
estimators see the freshest data, and one babbling ID cannot push the other sensors
out. The outputs are sent on their cycle because the tick's work is bounded.

:class:`LoadMeter` keeps, per status interval: input frames per second, frames shed,
CPU time of the process as a percentage of one core, and the 99th percentile of how
late the ticks started (the status line, sd_notify ``STATUS=`` and TiltDiagC).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass
from typing import Callable, Sequence

SHED_HOLD_S = 0.3  # DEGRADED stays this long after the last shed frame (no flicker)


def keep_newest(ids: Sequence[int], budget: int, per_id: int) -> list[int] | None:
    """Indices (ascending) of the frames to handle among ``ids`` (oldest first), or None
    for all of them: the newest ``per_id`` of each ID, at most ``budget`` in all."""
    n = len(ids)
    if n <= per_id or (n <= budget and max(Counter(ids).values()) <= per_id):
        return None  # the common case, settled in C
    counts: dict[int, int] = {}
    kept: list[int] = []
    get = counts.get
    for i in range(n - 1, -1, -1):
        can_id = ids[i]
        c = get(can_id, 0)
        if c < per_id:
            counts[can_id] = c + 1
            kept.append(i)
            if len(kept) >= budget:
                break
    if len(kept) == n:
        return None
    kept.reverse()
    return kept


def p99(samples: list[float]) -> float:
    """The 99th percentile (nearest rank) of ``samples``; nan when empty."""
    if not samples:
        return math.nan
    ordered = sorted(samples)
    return ordered[min(len(ordered) - 1, math.ceil(0.99 * len(ordered)) - 1)]


@dataclass(frozen=True)
class LoadFigures:
    """One status interval's figures."""

    frames_in_per_s: float = math.nan
    shed: int = 0            # shed in the interval
    shed_total: int = 0
    cpu_pct: float = math.nan  # of one core
    late_p99_ms: float = math.nan

    def text(self) -> str:
        def num(v: float, fmt: str) -> str:
            return "-" if math.isnan(v) else format(v, fmt)

        return (f"in {num(self.frames_in_per_s, '.0f')}/s, shed {self.shed} ({self.shed_total} total), "
                f"cpu {num(self.cpu_pct, '.1f')}%, p99 late {num(self.late_p99_ms, '.2f')} ms")


class LoadMeter:
    """Frames in, frames shed, tick lateness and CPU time between two :meth:`roll`\\ s.

    ``cpu`` is the process's CPU clock (``time.process_time``; one system call per
    roll), injectable for tests.
    """

    def __init__(self, cpu: Callable[[], float] = time.process_time) -> None:
        self._cpu = cpu
        self.frames_in = 0
        self.shed_total = 0
        self.late: list[float] = []
        self.figures = LoadFigures()
        self.shedding_until = -math.inf
        self._last: tuple[float, float, int, int] | None = None

    def note_shed(self, frames: int, now: float) -> None:
        self.shed_total += frames
        self.shedding_until = now + SHED_HOLD_S

    def shedding(self, now: float) -> bool:
        return now < self.shedding_until

    def roll(self, now: float) -> LoadFigures:
        """Close the interval ending ``now``: its figures, and start the next one."""
        cpu = self._cpu()
        if self._last is not None:
            t0, cpu0, in0, shed0 = self._last
            dt = now - t0
            if dt > 0:
                self.figures = LoadFigures(
                    frames_in_per_s=(self.frames_in - in0) / dt,
                    shed=self.shed_total - shed0,
                    shed_total=self.shed_total,
                    cpu_pct=100.0 * (cpu - cpu0) / dt,
                    late_p99_ms=1000.0 * p99(self.late),
                )
        self._last = (now, cpu, self.frames_in, self.shed_total)
        self.late.clear()  # in place: the scheduler appends to this list
        return self.figures
