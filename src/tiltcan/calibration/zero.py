"""Mounting zero, like an inclinometer's set-zero: the offset every output angle subtracts.

A log recorded with the body at rest at a known angle (default level) is run through
the estimators; ``estimation.mount_offset`` = mean primary estimate - known angle.

*At rest* is judged after the first :data:`SETTLE_S` seconds (the pendulum and the
filters settle) on 0.5 s window means, so vibration (which averages out) is allowed
but tilt motion is not:

* gyro: every window mean of (rate - the log's median rate) within
  +-:data:`REST_GYRO_DPS` (the median takes out the gyro's bias);
* pendulum: window means change by at most :data:`REST_PENDULUM_DPS` x 0.5 s from one
  window to the next, and span at most :data:`REST_PENDULUM_SPAN_DEG` over the log.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tiltcan.calibration.data import CalibrationError, Segment
from tiltcan.calibration.evaluate import events
from tiltcan.estimation.bank import EstimatorBank
from tiltcan.estimation.settings import EstimationSettings

SETTLE_S = 2.0
WINDOW_S = 0.5
MIN_REST_S = 3.0
REST_GYRO_DPS = 0.5
REST_PENDULUM_DPS = 0.5
REST_PENDULUM_SPAN_DEG = 0.3


@dataclass(frozen=True)
class Zero:
    offset: float  # deg, estimation.mount_offset
    measured: float  # mean primary estimate over the rest span, deg (before any offset)
    angle: float  # the known angle, deg
    seconds: float  # span judged at rest
    gyro_dev_dps: float  # largest window-mean gyro deviation
    pendulum_rate_dps: float  # largest window-to-window pendulum rate
    pendulum_span_deg: float


def _window_means(t: NDArray, v: NDArray, t0: float, t1: float) -> NDArray:
    edges = np.arange(t0, t1 + 1e-9, WINDOW_S)
    idx = np.searchsorted(t, edges)
    return np.array([v[a:b].mean() for a, b in zip(idx[:-1], idx[1:]) if b > a])


def judge_rest(seg: Segment) -> tuple[float, float, float, float, float]:
    """(t0, t1, gyro deviation, pendulum rate, pendulum span); CalibrationError if not at rest."""
    if seg.pendulum_t.size < 2 or seg.gyro_t.size < 2:
        raise CalibrationError(f"{seg.name}: a zero log needs PendulumAngle and GyroRate frames")
    t0 = max(seg.pendulum_t[0], seg.gyro_t[0]) + SETTLE_S
    t1 = min(seg.pendulum_t[-1], seg.gyro_t[-1])
    if t1 - t0 < MIN_REST_S:
        raise CalibrationError(f"{seg.name}: {max(t1 - t0, 0):.1f} s after the first {SETTLE_S:g} s; "
                               f"record at least {SETTLE_S + MIN_REST_S:g} s at rest")
    g = _window_means(seg.gyro_t, seg.gyro - np.median(seg.gyro), t0, t1)
    p = _window_means(seg.pendulum_t, seg.pendulum, t0, t1)
    gdev = float(np.max(np.abs(g)))
    prate = float(np.max(np.abs(np.diff(p))) / WINDOW_S) if p.size > 1 else 0.0
    pspan = float(np.ptp(p))
    if gdev > REST_GYRO_DPS or prate > REST_PENDULUM_DPS or pspan > REST_PENDULUM_SPAN_DEG:
        raise CalibrationError(
            f"{seg.name}: the body was not at rest (0.5 s means: gyro within +-{gdev:.2f} deg/s, limit "
            f"{REST_GYRO_DPS}; pendulum rate {prate:.2f} deg/s, limit {REST_PENDULUM_DPS}; pendulum span "
            f"{pspan:.2f} deg, limit {REST_PENDULUM_SPAN_DEG}); record the zero log with the vehicle "
            f"standing still at the known angle")
    return t0, t1, gdev, prate, pspan


def mounting_zero(seg: Segment, settings: EstimationSettings, angle: float = 0.0) -> Zero:
    """The mounting offset from a rest log at ``angle`` deg, with ``settings`` (offset ignored)."""
    import dataclasses

    t0, t1, gdev, prate, pspan = judge_rest(seg)
    s = dataclasses.replace(settings, mount_offset=0.0)
    bank = EstimatorBank(s)
    name = s.primary
    ts: list[float] = []
    vs: list[float] = []
    for kind, t, a, b in events(seg):
        if kind == 0:
            bank.on_pendulum(t, a)
        elif kind == 1:
            bank.on_gyro(t, a)
        elif kind == 2:
            bank.on_accel(t, a, b)
        if kind != 3 and t0 <= t <= t1:
            ts.append(t)
            vs.append(bank.estimates().value(name))
    v = np.asarray(vs)
    v = v[np.isfinite(v)]
    if v.size < 10:
        raise CalibrationError(f"{seg.name}: the primary estimator {name} gave no value over the rest span")
    measured = float(v.mean())
    return Zero(measured - angle, measured, angle, t1 - t0, gdev, prate, pspan)
