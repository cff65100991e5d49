"""What a batch run returns: every estimate after every event, and reads at tick times."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tiltcan.estimation.bank import Estimates

Array = NDArray[np.float64]
ANGLES = ("accel", "pendulum", "alg1", "alg2", "alg3", "kalman", "model")
VALUES = (*ANGLES, "rate", "gyro_bias")


@dataclass(frozen=True)
class BatchResult:
    """``values[name][e]``: what ``EstimatorBank.estimates()`` reports for ``name`` right after
    event ``e`` of the feed order (names: :data:`VALUES`; filtered angles when the output
    filter is on). ``clipped[e]``: an asin argument was clipped by event ``e``."""

    t: Array  # each event's timestamp, feed order
    values: dict[str, Array]
    clipped: NDArray[np.bool_]
    alg3_params: tuple[float, float, float, float]

    def __getitem__(self, name: str) -> Array:
        return self.values[name]

    def tick_index(self, ticks: Array) -> NDArray[np.int64]:
        """Per tick time T: the last event fed before T's tick fires (-1: none).

        The log loop (``logs.process.run_frames``) fires every due time ``<= t`` before it
        feeds a frame stamped ``t``. So a tick at T sees every event before the first one
        stamped ``>= T``: with time going back in the log, that is the running maximum of
        the timestamps that decides, and an event stamped exactly T comes after the tick.
        """
        run = np.maximum.accumulate(np.where(np.isnan(self.t), -np.inf, self.t)) if self.t.size else self.t
        return np.searchsorted(run, np.asarray(ticks, dtype=float), side="left") - 1

    def at_ticks(self, ticks: Array) -> dict[str, Array]:
        """Every value as the bank reports it at each tick time (nan before the first event)."""
        idx = self.tick_index(ticks)
        ok = idx >= 0
        out = {}
        for name, v in self.values.items():
            a = np.full(idx.shape, np.nan)
            a[ok] = v[idx[ok]]
            out[name] = a
        return out

    def asin_at_ticks(self, ticks: Array) -> NDArray[np.bool_]:
        """``take_asin_saturated()`` at each tick: a clip among the events since the previous tick."""
        idx = self.tick_index(ticks)
        count = np.concatenate([[0], np.cumsum(self.clipped)])
        c = count[idx + 1]
        prev = np.concatenate([[0], c[:-1]])
        return c > prev

    def estimates(self, e: int) -> Estimates:
        """The streaming ``Estimates`` after event ``e`` (supervision fields at their defaults)."""
        k, l, m, n = self.alg3_params
        return Estimates(**{name: float(v[e]) for name, v in self.values.items()}, k=k, l=l, m=m, n=n)
