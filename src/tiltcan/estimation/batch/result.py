"""What a batch run returns: every estimate after every event, and reads at tick times."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tiltcan.estimation.bank import Estimates

Array = NDArray[np.float64]
Index = NDArray[np.int64]
ANGLES = ("accel", "pendulum", "alg1", "alg2", "alg3", "kalman", "model", "adaptive")
VALUES = (*ANGLES, "rate", "gyro_bias")


def take(values: Array, idx: Index) -> Array:
    """``values[idx]``, nan where ``idx == -1``."""
    return np.concatenate(([np.nan], values))[idx + 1]


class BatchResult:
    """``result[name][e]``: what ``EstimatorBank.estimates()`` reports for ``name`` right
    after event ``e`` of the feed order (names: :data:`VALUES`, or those asked for; the
    filtered angles when the output filter is on). ``clipped[e]``: an asin argument was
    clipped by event ``e``.

    Values are held per source sample (``sources[name] = (values, index per event)``) and
    expanded to events only when read, so reading a few at tick times stays cheap.
    """

    def __init__(self, t: Array, sources: dict[str, tuple[Array, Index]], clipped: NDArray[np.bool_],
                 alg3_params: tuple[float, float, float, float]) -> None:
        self.t = t  # each event's timestamp, feed order
        self.sources = sources
        self.clipped = clipped
        self.alg3_params = alg3_params
        self._cache: dict[str, Array] = {}
        self._run: Array | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.sources)

    def __getitem__(self, name: str) -> Array:
        hit = self._cache.get(name)
        if hit is None:
            values, idx = self.sources[name]
            hit = self._cache[name] = take(values, idx)
        return hit

    @property
    def values(self) -> dict[str, Array]:
        return {name: self[name] for name in self.sources}

    def tick_index(self, ticks: Array) -> Index:
        """Per tick time T: the last event fed before T's tick fires (-1: none).

        The log loop (``logs.process.run_frames``) fires every due time ``<= t`` before it
        feeds a frame stamped ``t``. So a tick at T sees every event before the first one
        stamped ``>= T``: with time going back in the log, that is the running maximum of
        the timestamps that decides, and an event stamped exactly T comes after the tick.
        """
        if self._run is None:
            t = np.where(np.isnan(self.t), -np.inf, self.t)
            self._run = np.maximum.accumulate(t) if t.size else t
        return np.searchsorted(self._run, np.asarray(ticks, dtype=float), side="left") - 1

    def at_ticks(self, ticks: Array, names: tuple[str, ...] | None = None) -> dict[str, Array]:
        """The values (all, or ``names``) as the bank reports them at each tick time."""
        ev = self.tick_index(ticks)
        out = {}
        for name in names or self.sources:
            values, idx = self.sources[name]
            src = np.concatenate(([-1], idx))[ev + 1]
            out[name] = take(values, src)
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
        return Estimates(**{name: float(self[name][e]) for name in self.sources}, k=k, l=l, m=m, n=n)
