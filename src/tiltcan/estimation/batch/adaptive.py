"""``adaptive`` in the batch twins: the streaming estimator itself over the used samples.

The adaptive estimator (issue 10: the nonlinear pendulum model per gyro sample, the
innovation-adaptive measurement noise, the still fusion) is a recursion with branches
and no closed form to vectorise. Its own streaming object,
:class:`~tiltcan.estimation.adaptive.AdaptiveTilt`, is fed the very samples
:class:`~tiltcan.estimation.bank.EstimatorBank` feeds it, in feed order, with the gyro's
gap flag by the bank's rule (``GyroChannel.push``: the first used gyro sample, and each more
than ``gap_s`` after the previous one). The usual samples run compiled
(``_adaptive_kernel.pyx``, built at install: the same float operations in the same order, the
rest handed to the object's own methods); without the compiled module, or with
``fast=False``, every sample goes to the object's methods (the reference:
tests/estimation/test_adaptive_batch.py holds the two bit-identical). Accelerometer samples
are skipped when the estimator does nothing with them (``AdaptiveTilt.uses_accel``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from tiltcan.estimation.adaptive import AdaptiveTilt
from tiltcan.estimation.batch.inputs import ACCEL, GYRO, PENDULUM
from tiltcan.estimation.settings import EstimationSettings

try:  # compiled at install (hatch_build.py); where it is not, the streaming methods per sample
    from tiltcan.estimation.batch._adaptive_kernel import run_kernel
except ImportError:
    run_kernel = None

Array = NDArray[np.float64]


def adaptive_angles(settings: EstimationSettings, kind: NDArray[np.int8], t: Array, a: Array, b: Array,
                    reads: NDArray[np.int64] | None = None, fast: bool = True,
                    turn: tuple[Array, Array] | None = None) -> Array:
    """``AdaptiveTilt.angle`` (deg, before any mounting offset) after used samples ``reads``
    (sorted positions into ``kind``/``t``/``a``/``b``; all of them if None).

    ``kind[i]``: PENDULUM, GYRO or ACCEL of used sample ``i`` in feed order; ``a[i]`` its phi
    (deg), rate (deg/s) or AccelX, ``b[i]`` AccelY (m/s^2) or, for a pendulum sample, the
    apparent vertical's tilt beta (rad, 0 without turn compensation). ``turn``: (stiffness,
    LP(beta) in deg) per sample, read at pendulum samples (None: 1 and 0). ``fast``: the
    compiled hot path where it is built and applies; False: the streaming methods per sample."""
    est = AdaptiveTilt(settings.adaptive, settings.pendulum, settings.still, settings.accel)
    at = np.arange(kind.size, dtype=np.int64) if reads is None else np.asarray(reads, dtype=np.int64)
    before = est.angle  # what a read before any sample gives
    keep = np.ones(kind.size, dtype=bool) if est.uses_accel else kind != ACCEL
    pos = np.cumsum(keep) - 1  # per sample: the last kept one at or before it (-1: none)
    stops = sorted_unique(pos[at][pos[at] >= 0])
    k, t, a, b = kind[keep], t[keep], a[keep], b[keep]
    b = np.where(k == PENDULUM, np.nan_to_num(b, nan=0.0), b)  # a pendulum sample's beta: 0 if none
    if turn is None:
        fs, lp = np.ones(k.size), np.zeros(k.size)
    else:
        fs, lp = turn[0][keep], turn[1][keep]
    if fast and run_kernel is not None and applies(est):
        values = np.empty(stops.size)
        run_kernel(est, np.ascontiguousarray(k, dtype=np.int8), np.ascontiguousarray(t, dtype=np.float64),
                   np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64),
                   np.ascontiguousarray(fs, dtype=np.float64), np.ascontiguousarray(lp, dtype=np.float64),
                   (stops + 1).astype(np.int64), settings.gap_s, values)
    else:
        got = _run(est, k.tolist(), t.tolist(), a.tolist(), b.tolist(), fs.tolist(), lp.tolist(),
                   (stops + 1).tolist(), settings.gap_s)
        values = np.asarray(got, dtype=np.float64)
    out = np.full(at.size, before)
    if at.size:
        p = pos[at]
        ok = p >= 0
        out[ok] = values[np.searchsorted(stops, p[ok])]
    return out


def applies(est: AdaptiveTilt) -> bool:
    """The configuration the compiled hot path is written for: the nonlinear model and the still fusion on."""
    return est._nonlinear and est._still_on


def sorted_unique(x: NDArray[np.int64]) -> NDArray[np.int64]:
    """``np.unique(x)`` without importing numpy.ma (~10 ms of a ``process`` run's start-up)."""
    x = np.sort(x)
    return x[np.concatenate(([True], x[1:] != x[:-1]))] if x.size else x


def _run(est: AdaptiveTilt, ks: list[int], ts: list[float], xs: list[float], ys: list[float],
         zs: list[float], ws: list[float], stops: list[int], gap_s: float) -> list[float]:
    """The streaming methods sample by sample; ``est.angle`` after each ``stops[i]`` samples."""
    on_p, on_g, on_a = est.on_pendulum, est.on_gyro, est.on_accel
    angle = type(est).angle.fget
    got = []
    start = 0
    last_g = -math.inf
    for stop in stops:
        for kk, tt, x, y, z, w in zip(ks[start:stop], ts[start:stop], xs[start:stop], ys[start:stop],
                                      zs[start:stop], ws[start:stop]):
            if kk == GYRO:
                on_g(tt, x, tt - last_g > gap_s)  # GyroChannel.push's gap rule
                last_g = tt
            elif kk == PENDULUM:
                on_p(tt, x, y, z, w)
            else:
                on_a(x, y)
        start = stop
        got.append(angle(est))
    return got
