"""``adaptive`` in the batch twins: the streaming estimator itself over the used samples.

The adaptive estimator (issue 10: the nonlinear pendulum model per gyro sample, the
innovation-adaptive measurement noise, the still fusion) is a recursion with branches
and no closed form to vectorise. Its own streaming object,
:class:`~tiltcan.estimation.adaptive.AdaptiveTilt`, is fed the very samples
:class:`~tiltcan.estimation.bank.EstimatorBank` feeds it, in feed order, with the gyro's
gap flag by the bank's rule (``GyroChannel``: more than ``gap_s`` after the previous used
gyro sample, and the first): equal to the stream bit for bit, by construction, at the
streaming step's cost (~1 us per sample, benchmarks/bench_adaptive.py).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from tiltcan.estimation.adaptive import AdaptiveTilt
from tiltcan.estimation.batch.inputs import GYRO, PENDULUM
from tiltcan.estimation.settings import EstimationSettings

Array = NDArray[np.float64]


def adaptive_angles(settings: EstimationSettings, kind: NDArray[np.int8], t: Array, a: Array, b: Array,
                    reads: NDArray[np.int64] | None = None) -> Array:
    """``AdaptiveTilt.angle`` (deg, before any mounting offset) after used samples ``reads``
    (sorted positions into ``kind``/``t``/``a``/``b``; all of them if None).

    ``kind[i]``: PENDULUM, GYRO or ACCEL of used sample ``i`` in feed order; ``a[i]`` its phi
    (deg), rate (deg/s) or AccelX, ``b[i]`` AccelY (m/s^2)."""
    est = AdaptiveTilt(settings.adaptive, settings.pendulum, settings.still, settings.accel)
    n = int(kind.size)
    at = np.arange(n, dtype=np.int64) if reads is None else np.asarray(reads, dtype=np.int64)
    out = np.full(at.size, np.nan)
    if not at.size:
        return out
    on_p, on_g, on_a = est.on_pendulum, est.on_gyro, est.on_accel
    angle = type(est).angle.fget
    gap_s = settings.gap_s
    last_g = -math.inf
    ks, ts, xs, ys = kind.tolist(), t.tolist(), a.tolist(), b.tolist()
    i = 0
    got = []
    for stop in (at + 1).tolist():
        while i < stop:
            k = ks[i]
            tt = ts[i]
            if k == GYRO:
                on_g(tt, xs[i], tt - last_g > gap_s)
                last_g = tt
            elif k == PENDULUM:
                on_p(tt, xs[i])
            else:
                on_a(xs[i], ys[i])
            i += 1
        got.append(angle(est))
    out[:] = got
    return out
