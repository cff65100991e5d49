"""The output schedule over arrays: which ticks a run of frames releases, and before which frame.

``run_frames`` (logs/process.py) ticks each due time just before the first frame at or
after it, and after the last frame flushes the ticks due up to its timestamp. The schedule
starts at the first input frame (its anchor ``t0``); a slot is due at ``t0 + k * period``.
:class:`TickSchedule` gives those ticks for a whole log or for one chunk of it at a time
(the running maximum of the timestamps carried from chunk to chunk), in the order the
pipeline encodes them (due time, then priority, then name).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from tiltcan.errors import LogFormatError

if TYPE_CHECKING:
    from tiltcan.offline.plan import BatchPlan

MAX_OUTPUT_FRAMES = 50_000_000  # about 46 h of outputs at the default cycle times


class TooManyOutputs(LogFormatError):
    """The log's timestamps span more output frames than one run should make."""


class TickSchedule:
    """The ticks of a log, one run of frames after another (:meth:`take`)."""

    def __init__(self, plan: "BatchPlan") -> None:
        slots = plan.schedule.slots
        self.periods = [s.period for s in slots]
        prio = plan.schedule.priority
        rank = {name: r for r, name in enumerate(sorted(s.name for s in slots))}
        self.keys_p = np.array([prio.get(s.name, 0) for s in slots])
        self.keys_n = np.array([rank[s.name] for s in slots])
        self.t0: float | None = None  # the anchor: the first input frame's time
        self.running = -math.inf  # max timestamp of the frames after the anchor's, so far
        self.n_ticks = 0
        self.offset = 0  # file position of the run's first frame (for the error message)

    def take(self, t: np.ndarray, begin: int, flush: float | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tick times, position in ``t`` each is taken before, rows (tick index counted from
        the log's first, slot)) of the ticks the frames ``t[begin:]`` release (the anchor's
        frame is before ``begin``). ``flush``: the log's last timestamp, when ``t`` ends the
        log; the ticks due up to it that no frame released come after all of ``t``."""
        empty = np.zeros(0, dtype=np.int64)
        if self.t0 is None:
            return np.zeros(0), empty, np.zeros((0, 2), dtype=np.int64)
        t0 = self.t0
        after = t[begin:]
        running = np.maximum.accumulate(np.concatenate(([self.running], np.where(np.isnan(after), -np.inf, after))))
        lo, hi = float(running[0]), float(running[-1])
        self.running = hi
        top = max(hi, flush) if flush is not None and flush == flush else hi
        rows = sum((top - t0) / p for p in self.periods)
        if rows > MAX_OUTPUT_FRAMES:
            late = self.offset + begin + int(np.argmax(running[1:] >= top))
            raise TooManyOutputs(f"frame {late} is stamped {top - t0:.0f} s after the first input "
                                 f"frame ({rows:.3g} output frames): timestamps from another clock? split the log")
        if top < t0:
            return np.zeros(0), empty, np.zeros((0, 2), dtype=np.int64)
        due, slot_of = [], []
        for i, p in enumerate(self.periods):
            k0 = max(0, int(np.floor((lo - t0) / p)) - 1) if math.isfinite(lo) else 0
            k = np.arange(k0, int(np.floor((top - t0) / p)) + 2)
            d = t0 + k * p  # Slot.due: anchor + k * period
            due.append(d[(d > lo) & (d <= top)])
            slot_of.append(np.full(due[-1].size, i))
        d = np.concatenate(due)
        s = np.concatenate(slot_of)
        order = np.lexsort((self.keys_n[s], self.keys_p[s], d))
        d, s = d[order], s[order]
        first = np.ones(d.size, dtype=bool)  # d is sorted: np.unique without sorting it again
        first[1:] = d[1:] != d[:-1]
        tick_t, local = d[first], np.cumsum(first) - 1
        fed = np.searchsorted(running[1:], tick_t, side="left") + begin  # len(t) for the flushed ones
        rows_out = np.stack([local + self.n_ticks, s], axis=1)
        self.n_ticks += int(tick_t.size)
        return tick_t, fed, rows_out
