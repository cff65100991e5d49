"""Batch forms of the per-input front ends (``channels.py``, ``differentiator.py``).

Every function works on the *used* samples of one input (see ``inputs.accepted``),
in feed order, and reproduces the streaming channel after each of them:

* :func:`segments` -- restart flags (first sample, or more than ``gap_s`` after the last).
* :func:`prefilter` -- the cascade of exact first-order sections. Each section is
  the linear time-varying recursion ``y_k = e_k y_{k-1} + c_k`` (``e_k = exp(-dt_k / tau)``,
  first-order hold), a restart being ``e = 0, c = x``; solved with an associative
  prefix scan of affine maps (log2(n) numpy passes), not a loop.
* :func:`local_quadratic` -- the least-squares quadratic over the last ``w`` samples,
  its sums taken afresh per window (referenced to the newest sample) on a sliding
  window view; the stream keeps running sums rebuilt every ``w`` samples: the same
  fit up to rounding. The timestamps' sums (:func:`time_sums`) are kept apart, so a
  change of prefilter reuses them.
* :func:`window_slope` -- eq. (22), ``(G_k - G_{k-w}) / (t_k - t_{k-w})``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

Array = NDArray[np.float64]


def segments(t: Array, gap_s: float) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
    """(restart flag per sample, index of each sample within its segment)."""
    n = t.size
    restart = np.ones(n, dtype=bool)
    if n > 1:
        restart[1:] = (t[1:] - t[:-1]) > gap_s
    starts = np.flatnonzero(restart)
    seg_start = np.repeat(starts, np.diff(np.append(starts, n)))
    return restart, np.arange(n) - seg_start


def affine_scan(a: Array, c: Array) -> Array:
    """y_k = a_k y_{k-1} + c_k with y_{-1} = 0, for all k (Hillis-Steele prefix scan)."""
    a = a.copy()
    y = c.copy()
    n = y.shape[-1]
    s = 1
    while s < n:
        y[..., s:] = a[..., s:] * y[..., :-s] + y[..., s:]
        a[..., s:] = a[..., s:] * a[..., :-s]
        s *= 2
    return y


def prefilter(t: Array, x: Array, restart: NDArray[np.bool_], hz: float, order: int) -> Array:
    """``Prefilter`` (exact first-order sections, first-order hold) over a whole input."""
    if not hz > 0.0 or x.size == 0:
        return x
    tau = 1.0 / (2.0 * math.pi * hz)
    dt = np.empty_like(t)
    dt[0] = 1.0
    dt[1:] = t[1:] - t[:-1]
    dt[restart] = 1.0  # unused: the restart's map is y = x
    e = np.exp(-dt / tau)
    e[restart] = 0.0
    v = x
    for _ in range(max(1, int(order))):
        x0 = np.empty_like(v)
        x0[0] = v[0]
        x0[1:] = v[:-1]
        ts = tau * (v - x0) / dt
        c = v - ts + (ts - x0) * e  # y1 = x1 - tau s + (y0 - x0 + tau s) e, eq. of Prefilter.step
        c[restart] = v[restart]
        v = affine_scan(e, c)
    return v


@dataclass(frozen=True)
class TimeSums:
    """The timestamps' part of the quadratic fit per window (reused when only the
    prefilter changes): ``u`` = each window's times minus its newest, and the sums of
    its powers with the cofactors of the normal equations."""

    w: int
    u: Array  # (windows, w)
    u2: Array
    s1: Array
    s2: Array
    s3: Array
    m0: Array
    m1: Array
    m2: Array
    s4: Array
    det: Array


def time_sums(t: Array, window: int) -> TimeSums | None:
    w = max(3, int(window))
    if t.size < w:
        return None
    u = sliding_window_view(t, w) - t[w - 1:, None]  # row j: samples j .. j+w-1, newest last
    u2 = u * u
    s0 = float(w)
    s1 = u.sum(axis=1)
    s2 = u2.sum(axis=1)
    s3 = np.einsum("ij,ij->i", u2, u)
    s4 = np.einsum("ij,ij->i", u2, u2)
    m0 = s2 * s4 - s3 * s3
    m1 = s1 * s4 - s2 * s3
    m2 = s1 * s3 - s2 * s2
    det = s0 * m0 - s1 * m1 + s2 * m2
    return TimeSums(w, u, u2, s1, s2, s3, m0, m1, m2, s4, det)


def local_quadratic(ts: TimeSums | None, y: Array, pos: NDArray[np.int64], window: int) -> tuple[Array, Array]:
    """(slope, curvature) at each sample of the quadratic fitted to its last ``w`` samples
    (``LocalQuadratic``); nan until the window is full since the last restart."""
    w = max(3, int(window))
    n = y.size
    d1 = np.full(n, np.nan)
    d2 = np.full(n, np.nan)
    if ts is None:
        return d1, d2
    v = sliding_window_view(y, w) - y[w - 1:, None]
    r0 = v.sum(axis=1)
    r1 = np.einsum("ij,ij->i", v, ts.u)
    r2 = np.einsum("ij,ij->i", v, ts.u2)
    s0, s1, s2, s3, s4 = float(w), ts.s1, ts.s2, ts.s3, ts.s4
    # Cramer's rule on the normal equations, as LocalQuadratic.derivatives
    db = s0 * (r1 * s4 - s3 * r2) - r0 * ts.m1 + s2 * (s1 * r2 - r1 * s2)
    dc = s0 * (s2 * r2 - r1 * s3) - s1 * (s1 * r2 - r1 * s2) + r0 * ts.m2
    with np.errstate(divide="ignore", invalid="ignore"):
        b = db / ts.det
        c = dc / ts.det
    bad = ts.det == 0.0
    b[bad] = np.nan
    c[bad] = np.nan
    last = slice(w - 1, None)
    d1[last] = b  # the reference is the newest sample: u_n = 0
    d2[last] = 2.0 * c
    full = pos >= w - 1
    d1[~full] = np.nan
    d2[~full] = np.nan
    return d1, d2


def window_slope(t: Array, y: Array, pos: NDArray[np.int64], window: int) -> Array:
    """Eq. (22) over ``w`` intervals with real timestamps; nan until ``w + 1`` samples since the restart."""
    w = max(1, int(window))
    out = np.full(y.size, np.nan)
    if y.size > w:
        dt = t[w:] - t[:-w]
        with np.errstate(divide="ignore", invalid="ignore"):
            out[w:] = np.where(dt > 0.0, (y[w:] - y[:-w]) / dt, np.nan)  # eq. 22
        out[pos < w] = np.nan
    return out
