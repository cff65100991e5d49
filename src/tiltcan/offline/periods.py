"""InputState's period estimate (pipeline/inputs.py) over a whole array of frame times.

The same floating-point operations as ``InputState.accept``, in the same order per frame,
so the result is bit-identical: where the span breaks depends only on the intervals, so
the spans, the block maxima and the period are each one array expression.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from tiltcan.pipeline.inputs import _GAP_PERIODS, HOLD_FRAMES, SPAN_FRAMES


@dataclass
class Periods:
    period: np.ndarray          # the period after each frame (nan while unknown)
    anchor: int                 # index of the oldest frame in the last frame's span
    intervals: tuple[float, float]
    block_max: float
    prior_max: float


def span_periods(t: np.ndarray) -> Periods:
    """The period after each frame of ``t`` (non-empty, non-decreasing) fed to a fresh InputState."""
    n = t.size
    j = np.arange(n)
    dt = np.diff(t)
    inf = np.full(2, np.inf)
    # for frame k >= 1 (its interval dt[k-1]): the two intervals before, inf where none
    last = np.concatenate((inf[:1], dt[:-1]))[:dt.size]
    before = np.concatenate((inf, dt[:-2]))[:dt.size]
    breaks = np.concatenate(([True], dt >= _GAP_PERIODS * np.minimum(last, before)))
    first = np.maximum.accumulate(np.where(breaks, j, 0))   # the span's first possible frame
    anchor = np.maximum(j - SPAN_FRAMES, first)
    count = j - anchor
    with np.errstate(invalid="ignore", divide="ignore"):  # count 0: 0 / 0, replaced
        span = np.where(count > 0, (t - t[anchor]) / count, -np.inf)  # the same division per frame
    blocks = -(-n // HOLD_FRAMES)
    padded = np.full(blocks * HOLD_FRAMES, -np.inf)
    padded[:n] = span
    run = np.maximum.accumulate(padded.reshape(blocks, HOLD_FRAMES), axis=1)  # block_max
    prior = np.concatenate(([-np.inf], run[:-1, -1]))                          # prior_max
    longest = np.maximum(run, prior[:, None]).ravel()[:n]
    period = np.where(longest > 0.0, longest, np.nan)
    k = n - 1
    intervals = (float(dt[-1]), float(dt[-2]) if n > 2 else np.inf) if n > 1 else (np.inf, np.inf)
    return Periods(period, int(anchor[k]), intervals, float(run.ravel()[k]), float(prior[k // HOLD_FRAMES]))


@dataclass
class Carried:
    """:func:`carried_periods`: the periods, and the state the InputState has after them."""

    period: np.ndarray
    span_times: list[float]     # the span's times after the last frame (InputState.span_times)
    intervals: tuple[float, float]
    block_max: float
    prior_max: float


def carried_periods(t: np.ndarray, frames: int, span_times: Sequence[float], last_time: float,
                    intervals: tuple[float, float], block_max: float, prior_max: float) -> Carried:
    """The period after each frame of ``t`` (non-empty, each after the one before and after
    ``last_time``) fed to an InputState that has taken ``frames`` > 0 frames already and holds
    the other arguments (a chunk of a log after the ones before it): the same operations as
    :meth:`InputState.accept` per frame, as :func:`span_periods` does for a fresh one."""
    n = t.size
    prefix = np.asarray(span_times, dtype=np.float64)  # the span so far (ends at last_time)
    m = prefix.size
    ext = np.concatenate((prefix, t))
    j = np.arange(m, m + n)  # the new frames' positions in ext
    dt = np.diff(np.concatenate(([last_time], t)))
    hist = np.concatenate(([intervals[1], intervals[0]], dt))  # oldest first: before, last, then dt
    last, before = hist[1:n + 1], hist[:n]
    breaks = dt >= _GAP_PERIODS * np.minimum(last, before)
    first = np.maximum.accumulate(np.where(breaks, j, 0))  # the span's first frame (0: the carried span's)
    anchor = np.maximum(j - SPAN_FRAMES, first)
    count = j - anchor
    with np.errstate(invalid="ignore", divide="ignore"):
        span = np.where(count > 0, (ext[j] - ext[anchor]) / count, -np.inf)
    offset = frames % HOLD_FRAMES  # the new frames' place in their first block of HOLD_FRAMES
    blocks = -(-(offset + n) // HOLD_FRAMES)
    padded = np.full(blocks * HOLD_FRAMES, -np.inf)
    padded[offset:offset + n] = span
    if offset:
        padded[offset - 1] = block_max  # the block goes on: its maximum so far
    run = np.maximum.accumulate(padded.reshape(blocks, HOLD_FRAMES), axis=1)
    prior = np.concatenate(([prior_max if offset else block_max], run[:-1, -1]))
    longest = np.maximum(run, prior[:, None]).ravel()[offset:offset + n]
    period = np.where(longest > 0.0, longest, np.nan)
    k = offset + n - 1
    new_intervals = (float(dt[-1]), float(dt[-2]) if n > 1 else float(intervals[0]))
    return Carried(period, ext[int(anchor[-1]):].tolist(), new_intervals, float(run.ravel()[k]),
                   float(prior[k // HOLD_FRAMES]))
