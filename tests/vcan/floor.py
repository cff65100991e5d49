"""The guest's own timing floor, and the stalls it shows.

The UML guest shares a host that itself shares a hypervisor: now and then the whole
guest stops for 10-200 ms (seen on an otherwise idle host: a bare `cangen -g 10` had
p99 periods of 26-176 ms). Nothing the daemon does can keep time through that, and a
timing bound that ignores it fails on the neighbours' load, not on the daemon.

So each timed phase runs a floor beside the daemon: `cangen -g 10` (C, one send per
10 ms sleep) at SCHED_FIFO 20, above the daemon's FIFO 10 and everything else in the
guest, so that nothing *in the guest* delays it; its recorded frames show what the host
did to the whole guest. A gap between two floor frames longer than the floor's median
period by more than ``STALL_SLACK_S`` is a stall. The tests judge the daemon everywhere
else and require that most of the phase was judged: a daemon that falls behind on its
own is late outside the stalls, where the floor kept time.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

FLOOR_ID = 0x7B0
# A gap up to this much longer than the floor's median is jitter the bounds already allow
# (TiltEstimate's p99 at most 15 ms: 5 ms over the period); beyond it, the guest stalled.
STALL_SLACK_S = 0.005

# bash: floor_on / floor_off around a timed phase (COMMON's `rec` records 0x7B0)
FLOOR_SH = r"""
floor_on() { chrt -f 20 cangen "$CAN" -I 7B0 -L 8 -D i -g 10 & FLOOR_PID=$!; }
floor_off() { kill "$FLOOR_PID" 2>/dev/null || true; wait "$FLOOR_PID" 2>/dev/null || true; }
"""


@dataclass(frozen=True)
class Floor:
    """The floor's frame times (candump's kernel stamps) and the stalls between them."""

    t: np.ndarray

    @classmethod
    def from_frames(cls, frames, t0: float = -np.inf, t1: float = np.inf) -> "Floor":
        return cls(np.array(sorted(f.t for f in frames if f.can_id == FLOOR_ID and t0 <= f.t <= t1)))

    @property
    def median(self) -> float:
        return float(np.median(np.diff(self.t))) if self.t.size > 2 else np.nan

    @cached_property
    def stalls(self) -> list[tuple[float, float]]:
        """(last frame before, first frame after) of every gap the guest did not keep."""
        if self.t.size < 3:
            return []
        d = np.diff(self.t)
        i = np.flatnonzero(d > self.median + STALL_SLACK_S)
        return [(float(self.t[k]), float(self.t[k + 1])) for k in i]

    def judged(self, t0, t1, after: float = 0.0) -> np.ndarray:
        """Per interval [t0, t1] (arrays): True where it lies inside the floor's record and
        overlaps no stall nor its ``after`` seconds of recovery (elsewhere the guest's own
        timing is unknown). The one rule behind the three views below."""
        a, b = np.asarray(t0, dtype=float), np.asarray(t1, dtype=float)
        if self.t.size < 3:
            return np.zeros(np.broadcast(a, b).shape, dtype=bool)
        ok = (a >= self.t[0]) & (b <= self.t[-1])
        for s0, s1 in self.stalls:
            ok &= ~((a < s1 + after) & (b > s0))
        return ok

    def excused(self, t0: float, t1: float, after: float = 0.0) -> bool:
        """[t0, t1] is not judged (see :meth:`judged`)."""
        return not bool(self.judged(t0, t1, after))

    def mask(self, times, after: float = 0.0) -> np.ndarray:
        """Per time: True where it is judged."""
        ts = np.asarray(times, dtype=float)
        return self.judged(ts, ts, after)

    def periods_mask(self, times, after: float = 0.0) -> np.ndarray:
        """Per period between consecutive ``times``: True where it is judged."""
        ts = np.asarray(times, dtype=float)
        return self.judged(ts[:-1], ts[1:], after)

    def stalled_s(self, t0: float, t1: float, after: float = 0.0) -> float:
        """Seconds of [t0, t1] within a stall (plus ``after``) or outside the record."""
        lo, hi = max(t0, self.t[0]) if self.t.size else t1, min(t1, self.t[-1]) if self.t.size else t1
        spans = [(max(lo, s0), min(hi, s1 + after)) for s0, s1 in self.stalls]
        merged: list[list[float]] = []
        for a, b in sorted(s for s in spans if s[1] > s[0]):
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        return (t1 - t0) - max(0.0, hi - lo) + sum(b - a for a, b in merged)

    def describe(self, t0: float = -np.inf, t1: float = np.inf) -> str:
        st = [(a, b) for a, b in self.stalls if t0 <= a <= t1]
        if self.t.size < 3:
            return "floor: no record"
        d = np.diff(self.t)
        longest = max((b - a for a, b in st), default=0.0)
        return (f"floor: median {self.median * 1e3:.2f} ms, p99 {np.percentile(d, 99) * 1e3:.1f} ms, "
                f"{len(st)} stalls (longest {longest * 1e3:.0f} ms)")
