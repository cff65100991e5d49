"""Batch forms of the per-input front ends (``channels.py``, ``differentiator.py``).

Every function works on the *used* samples of one input (see ``inputs.accepted``),
in feed order, and reproduces the streaming channel after each of them:

* :func:`segments` -- restart flags (first sample, or more than ``gap_s`` after the last).
* :func:`prefilter` -- the cascade of exact first-order sections. Each section is
  the linear time-varying recursion ``y_k = e_k y_{k-1} + c_k`` (``e_k = exp(-dt_k / tau)``,
  first-order hold), a restart being ``e = 0, c = x``; solved with a blocked scan
  (one numpy pass per position of a 64-sample block, a float loop over blocks).
* :func:`local_quadratic` -- the least-squares quadratic over the last ``w`` samples
  with the stream's own running sums (rebuilt every ``w`` samples), replayed by a
  sequential ``np.add.accumulate`` per rebuild period: the same additions in the same
  order. The timestamps' part (:func:`time_sums`) is kept apart, so a change of
  prefilter reuses it.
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


SCAN_BLOCK = 64  # samples per block of the blocked scan


def affine_scan(a: Array, c: Array) -> Array:
    """y_k = a_k y_{k-1} + c_k with y_{-1} = 0, for all k (1-D), as a blocked scan.

    The samples are laid out in blocks of ``SCAN_BLOCK``: one numpy pass per position
    runs the recursion inside every block at once from a zero start, together with the
    product of the a's (``np.cumprod`` along the block); a float loop over the blocks
    carries each block's end into the next; one vector operation adds ``A_k y_start``.
    O(n) work, the same terms as the sequential recursion, associated differently.
    """
    n = c.size
    if n == 0:
        return c.copy()
    B = SCAN_BLOCK
    nb = -(-n // B)
    pad = nb * B - n
    aa = np.concatenate([a, np.ones(pad)]).reshape(nb, B).T.copy()  # (position, block)
    cc = np.concatenate([c, np.zeros(pad)]).reshape(nb, B).T.copy()  # rows contiguous, as y's
    y = np.empty_like(cc)
    y[0] = cc[0]
    for p in range(1, B):  # y_p = a_p y_{p-1} + c_p: the product, then the sum, in place
        np.multiply(aa[p], y[p - 1], out=y[p])
        y[p] += cc[p]
    A = np.cumprod(aa, axis=0)
    carry = [0.0] * nb
    prev = 0.0
    ends, prods = y[-1].tolist(), A[-1].tolist()
    for i in range(nb):  # y at each block's end, from the previous block's
        carry[i] = prev
        prev = ends[i] + prods[i] * prev
    y += A * np.asarray(carry)[None, :]
    return y.T.reshape(-1)[:n]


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
    """``LocalQuadratic``'s running sums, laid out per rebuild period, for one window.

    The stream rebuilds its sums from the window every ``w`` samples (referenced to
    the sample it rebuilds at), and in between drops the oldest sample's terms and adds
    the newest's. Row ``i`` holds period ``i``: the ``w`` window terms of the rebuild
    (oldest first; zero before a restart), then ``-old, +new`` for each of the next
    ``w - 1`` samples. ``np.add.accumulate`` along the row -- a sequential sum -- then
    performs the stream's additions in the stream's order. Only the timestamps'
    part is here (kept per window and gap); the values' part is per prefilter.
    """

    w: int
    idx: NDArray[np.int64]  # (periods, 3w - 2): sample of each term
    sign: Array  # +1 added, -1 dropped, 0 absent
    y_ref: NDArray[np.int64]  # (periods,): the rebuild sample (the sums' reference)
    u: Array  # t[idx] - t_ref, times sign
    u2: Array  # u * u, times sign
    take: tuple[NDArray[np.int64], NDArray[np.int64]]  # (row, column) of each ready sample's sums
    out: NDArray[np.int64]  # the ready samples
    un: Array  # their time minus the reference
    s: tuple[Array, ...]  # s0 .. s4 at the ready samples
    m: tuple[Array, Array, Array, Array]  # m0, m1, m2, det


_COLUMN_LOOP = 64  # rows at most this long are summed one column at a time for all rows


def running_sums(parts: tuple[Array, ...], rows: NDArray[np.int64], cols: NDArray[np.int64]) -> list[Array]:
    """``np.add.accumulate(p, axis=1)[rows, cols]`` for each ``(periods, columns)`` part: the
    same sequential sum along each row (``s_c = s_{c-1} + x_c``), computed a column at a time
    for every row and part at once (numpy's accumulate runs row by row)."""
    n_rows, n_cols = parts[0].shape
    if n_cols > _COLUMN_LOOP:
        return [np.add.accumulate(p, axis=1).ravel()[rows * n_cols + cols] for p in parts]
    k = len(parts)
    acc = np.empty((n_cols, k, n_rows))
    for i, p in enumerate(parts):
        acc[:, i, :] = p.T
    for c in range(1, n_cols):
        acc[c] += acc[c - 1]
    flat = acc.reshape(-1)
    at = cols * (k * n_rows) + rows
    return [flat[at + i * n_rows] for i in range(k)]


def time_sums(t: Array, pos: NDArray[np.int64], window: int) -> TimeSums | None:
    w = max(3, int(window))
    n = t.size
    if n == 0:
        return None
    seg0 = np.arange(n) - pos  # each sample's segment start
    ref = np.flatnonzero(pos % w == 0)  # rebuilds (LocalQuadratic._rebuild)
    win = ref[:, None] + np.arange(-w + 1, 1)[None, :]
    win_ok = win >= seg0[ref][:, None]
    j = np.arange(1, w)
    q = ref[:, None] + j[None, :]  # the samples after the rebuild, until the next one
    q_ok = q < n
    qc = np.minimum(q, n - 1)
    q_ok &= seg0[qc] == seg0[ref][:, None]
    drop_ok = q_ok & (pos[qc] >= w)  # the window was full: the oldest leaves first
    idx = np.empty((ref.size, 3 * w - 2), dtype=np.int64)
    sign = np.zeros(idx.shape)
    idx[:, :w] = np.maximum(win, 0)
    sign[:, :w] = win_ok
    idx[:, w::2] = np.maximum(qc - w, 0)
    sign[:, w::2] = -1.0 * drop_ok
    idx[:, w + 1::2] = qc
    sign[:, w + 1::2] = q_ok
    raw = t[idx] - t[ref][:, None]
    sq = raw * raw  # the same products as before, each formed once
    u = raw * sign
    u2 = sq * sign
    u3 = (sq * raw) * sign
    u4 = (sq * sq) * sign
    cols = np.concatenate([[w - 1], w + 2 * j - 1])  # after each sample of the period
    rows = np.repeat(np.arange(ref.size), w)
    cc = np.tile(cols, ref.size)
    sample = np.concatenate([ref[:, None], q], axis=1).reshape(-1)
    ok = np.concatenate([np.ones((ref.size, 1), dtype=bool), q_ok], axis=1).reshape(-1)
    ready = ok & (pos[np.minimum(sample, n - 1)] >= w - 1)
    rows, cc, out = rows[ready], cc[ready], sample[ready]
    s0, s1, s2, s3, s4 = running_sums((sign, u, u2, u3, u4), rows, cc)
    m0 = s2 * s4 - s3 * s3
    m1 = s1 * s4 - s2 * s3
    m2 = s1 * s3 - s2 * s2
    det = s0 * m0 - s1 * m1 + s2 * m2
    un = t[out] - t[ref[rows]]
    return TimeSums(w, idx, sign, ref, u, u2, (rows, cc), out, un, (s0, s1, s2, s3, s4), (m0, m1, m2, det))


def local_quadratic(ts: TimeSums | None, y: Array, n: int) -> tuple[Array, Array]:
    """(slope, curvature) after each sample of the quadratic fitted to its last ``w`` samples
    (``LocalQuadratic.derivatives``, its running sums replayed); nan until the window is full."""
    d1 = np.full(n, np.nan)
    d2 = np.full(n, np.nan)
    if ts is None or ts.out.size == 0:
        return d1, d2
    v = (y[ts.idx] - y[ts.y_ref][:, None])
    # v * (u sign) = (v * u) sign: the sign is exact
    r0, r1, r2 = running_sums((v * ts.sign, v * ts.u, v * ts.u2), *ts.take)
    s0, s1, s2, s3, s4 = ts.s
    m0, m1, m2, det = ts.m
    # Cramer's rule on the normal equations, as LocalQuadratic.derivatives
    db = s0 * (r1 * s4 - s3 * r2) - r0 * m1 + s2 * (s1 * r2 - r1 * s2)
    dc = s0 * (s2 * r2 - r1 * s3) - s1 * (s1 * r2 - r1 * s2) + r0 * m2
    with np.errstate(divide="ignore", invalid="ignore"):
        b = db / det
        c = dc / det
    bad = det == 0.0
    b[bad] = np.nan
    c[bad] = np.nan
    d1[ts.out] = b + 2.0 * c * ts.un
    d2[ts.out] = 2.0 * c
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
