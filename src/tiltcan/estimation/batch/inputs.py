"""The samples a batch run consumes: per-input arrays plus the order the bank is fed in.

The Kalman filter and the gyro-driven model depend on how the inputs interleave,
so :class:`BatchInputs` keeps, besides each input's ``(t, values)`` arrays, the
feed order: ``kind[e]`` (which input event ``e`` is) and ``index[e]`` (its row in
that input's arrays). ``kind == OTHER`` marks a frame that reaches the log loop but
not the bank (another ID, a rejected frame): it changes no estimate, but its
timestamp lets output ticks fire (``BatchResult.at_ticks``).

Acceptance is the streaming bank's, vectorised: a sample is used iff its value
is finite and its time is finite and after every earlier *used* sample of the
same input. Since a rejected finite sample is never later than the newest used
one, "after the running maximum of the earlier finite samples" is the same test.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

PENDULUM, GYRO, ACCEL, OTHER = 0, 1, 2, -1
Array = NDArray[np.float64]


def _f(a: object) -> Array:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1))


def accepted(t: Array, finite_value: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The bank's rule: value finite, ``t`` finite and after every earlier used sample."""
    ok = finite_value & np.isfinite(t)
    prev = np.where(ok, t, -np.inf)
    run = np.maximum.accumulate(prev)
    before = np.empty_like(run)
    if run.size:
        before[0] = -np.inf
        before[1:] = run[:-1]
    return ok & (t > before)


@dataclass(frozen=True)
class BatchInputs:
    """Sample arrays per input (s, deg, deg/s, m/s^2) and the feed order.

    Build with :meth:`from_arrays` (events merged by time) or :meth:`from_events`
    (the order a log gave them in).
    """

    pendulum_t: Array
    pendulum_deg: Array
    gyro_t: Array
    gyro_dps: Array
    accel_t: Array
    accel_x: Array
    accel_y: Array
    kind: NDArray[np.int8]  # per event: PENDULUM, GYRO, ACCEL or OTHER
    index: NDArray[np.int64]  # per event: row in that input's arrays (OTHER: row in other_t)
    other_t: Array = field(default_factory=lambda: np.empty(0))

    @classmethod
    def from_arrays(
        cls,
        pendulum: tuple[object, object] | None = None,
        gyro: tuple[object, object] | None = None,
        accel: tuple[object, object, object] | None = None,
    ) -> "BatchInputs":
        """Events merged by timestamp; ties (and nan times, last) in the order pendulum, gyro, accel.

        That is the order of a stable sort of pendulum + gyro + accel samples by time
        (the simulator replay of ``tests/estimation``). A log's own order may differ:
        use :meth:`from_events` for it.
        """
        pt, pv = (_f(pendulum[0]), _f(pendulum[1])) if pendulum is not None else (_f([]), _f([]))
        gt, gv = (_f(gyro[0]), _f(gyro[1])) if gyro is not None else (_f([]), _f([]))
        if accel is not None:
            at, ax, ay = _f(accel[0]), _f(accel[1]), _f(accel[2])
        else:
            at, ax, ay = _f([]), _f([]), _f([])
        t = np.concatenate([pt, gt, at])
        a = np.concatenate([pv, gv, ax])
        b = np.concatenate([np.full(pt.size, np.nan), np.full(gt.size, np.nan), ay])
        kind = np.concatenate([np.full(pt.size, PENDULUM), np.full(gt.size, GYRO), np.full(at.size, ACCEL)])
        order = np.argsort(t, kind="stable")
        return cls.from_events(kind[order], t[order], a[order], b[order])

    @classmethod
    def from_events(cls, kind: object, t: object, a: object, b: object | None = None) -> "BatchInputs":
        """Events in feed order: ``kind[e]`` in {PENDULUM, GYRO, ACCEL, OTHER}, time ``t[e]``,
        value ``a[e]`` (phi deg, rate deg/s or AccelX) and ``b[e]`` (AccelY; ignored otherwise)."""
        k = np.asarray(kind, dtype=np.int8).reshape(-1)
        t = _f(t)
        a = _f(a)
        b = _f(b) if b is not None else np.full(t.size, np.nan)
        if not (k.size == t.size == a.size == b.size):
            raise ValueError("kind, t, a and b must have the same length")
        index = np.zeros(k.size, dtype=np.int64)
        cols = []
        for code in (PENDULUM, GYRO, ACCEL, OTHER):
            sel = np.flatnonzero(k == code)
            index[sel] = np.arange(sel.size)
            cols.append(sel)
        p, g, acc, o = cols
        return cls(t[p], a[p], t[g], a[g], t[acc], a[acc], b[acc], k, index, t[o])

    @property
    def n_events(self) -> int:
        return int(self.kind.size)

    def flat_rows(self) -> NDArray[np.int64]:
        """Per event: its row in pendulum + gyro + accel + other samples laid end to end."""
        off = np.cumsum([0, self.pendulum_t.size, self.gyro_t.size, self.accel_t.size])
        k = self.kind.astype(np.intp)
        return off[k] + self.index  # kind -1 (OTHER) picks the last offset: the other rows

    def event_t(self) -> Array:
        """Each event's timestamp, in feed order."""
        flat = np.concatenate([self.pendulum_t, self.gyro_t, self.accel_t, self.other_t])
        return flat[self.flat_rows()]

    def masks(self) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
        """Which pendulum, gyro and accel samples the bank uses (per input's rows)."""
        # acceptance depends on the per-input order, which is the feed order restricted to that input
        return (
            accepted(self.pendulum_t, np.isfinite(self.pendulum_deg)),
            accepted(self.gyro_t, np.isfinite(self.gyro_dps)),
            accepted(self.accel_t, np.isfinite(self.accel_x) & np.isfinite(self.accel_y)),
        )
