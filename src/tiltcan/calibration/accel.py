"""The accelerometer's offsets from still holds at several angles (``--fit accel``).

Like a commercial inclinometer's multi-position calibration: the rig is held still at
three or more angles spanning 20 deg or more with the potentiometer connected
(`tiltcan simulate --scenario calibration-holds`). Still windows (``WINDOW_S``) are
those whose PotAngle mean moves by less than ``STILL_POT_DEG`` from both neighbours;
in each, the accelerometer's mean specific force (vibration and noise average out) is

    AccelX = G sin(theta) + offset_x,   AccelY = G cos(theta) + offset_y      (eq. 1 at rest)

with theta the window's PotAngle mean. The offsets minimise eq. 1's angle error
``atan2(AccelX - offset_x, AccelY - offset_y) - theta`` over all windows (Gauss-Newton):
what the tilt needs, free of the sensitivity G, which is reported (mean |f|), not used.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tiltcan.calibration.data import CalibrationError, Segment

WINDOW_S = 0.5
STILL_POT_DEG = 0.03
MIN_SPAN_DEG = 20.0
MIN_WINDOWS = 6
GN_STEPS = 4
HOLDS_HINT = ("record still holds at three or more angles spanning 20 deg or more with the "
              "potentiometer connected, 10 s or more each (e.g. `tiltcan simulate --scenario calibration-holds`)")


@dataclass(frozen=True)
class AccelFit:
    offset_x: float  # m/s^2
    offset_y: float
    gravity: float  # G, m/s^2
    windows: int
    span_deg: float
    rms_before_deg: float  # eq. 1's error over the still windows, raw
    rms_after_deg: float  # and with the offsets removed
    offset_x_sigma: float  # standard errors of the offsets, m/s^2
    offset_y_sigma: float


def _means(t: NDArray, v: NDArray, edges: NDArray) -> NDArray:
    idx = np.searchsorted(t, edges)
    return np.array([v[a:b].mean() if b > a else np.nan for a, b in zip(idx[:-1], idx[1:])])


def still_windows(seg: Segment) -> tuple[NDArray, NDArray, NDArray]:
    """(pot mean deg, AccelX mean, AccelY mean) of the still windows of one log."""
    if seg.pot_t.size < 2 or seg.accel_t.size < 2:
        return np.empty(0), np.empty(0), np.empty(0)
    t0 = max(seg.pot_t[0], seg.accel_t[0])
    t1 = min(seg.pot_t[-1], seg.accel_t[-1])
    edges = np.arange(t0, t1 + 1e-9, WINDOW_S)
    if edges.size < 4:
        return np.empty(0), np.empty(0), np.empty(0)
    pot = _means(seg.pot_t, seg.pot, edges)
    ax = _means(seg.accel_t, seg.accel_x, edges)
    ay = _means(seg.accel_t, seg.accel_y, edges)
    d = np.abs(np.diff(pot))
    still = np.zeros(pot.size, dtype=bool)
    still[1:-1] = (d[:-1] < STILL_POT_DEG) & (d[1:] < STILL_POT_DEG)
    still &= np.isfinite(pot) & np.isfinite(ax) & np.isfinite(ay)
    return pot[still], ax[still], ay[still]


def fit_accel(segs: Sequence[Segment]) -> AccelFit:
    parts = [still_windows(s) for s in segs]
    pot = np.concatenate([p[0] for p in parts])
    ax = np.concatenate([p[1] for p in parts])
    ay = np.concatenate([p[2] for p in parts])
    span = float(pot.max() - pot.min()) if pot.size else 0.0
    if pot.size < MIN_WINDOWS or span < MIN_SPAN_DEG:
        raise CalibrationError(
            f"accel: {pot.size} still {WINDOW_S:g} s windows spanning {span:.1f} deg (need {MIN_WINDOWS} "
            f"spanning {MIN_SPAN_DEG:g} deg); {HOLDS_HINT}")
    th = np.radians(pot)
    ox = oy = 0.0
    for _ in range(GN_STEPS):  # Gauss-Newton on the angle error (scale-free: eq. 1 is a ratio)
        x, y = ax - ox, ay - oy
        r2 = x * x + y * y
        e = np.arctan2(x, y) - th
        J = np.column_stack([-y / r2, x / r2])  # d atan2(ax - ox, ay - oy) / d(ox, oy)
        (dx, dy), *_ = np.linalg.lstsq(J, -e, rcond=None)
        ox, oy = ox + float(dx), oy + float(dy)
    g = float(np.mean(np.hypot(ax - ox, ay - oy)))
    x, y = ax - ox, ay - oy
    r2 = x * x + y * y
    J = np.column_stack([-y / r2, x / r2])
    res = np.arctan2(x, y) - th
    dof = max(pot.size - 2, 1)
    cov = float(res @ res) / dof * np.linalg.inv(J.T @ J)  # (ox, oy), (m/s^2)^2
    sx, sy = (float(v) for v in np.sqrt(np.diag(cov)))

    def rms(ox_: float, oy_: float) -> float:
        e = np.degrees(np.arctan2(ax - ox_, ay - oy_)) - pot
        return float(np.sqrt(np.mean(e * e)))

    return AccelFit(float(ox), float(oy), float(g), int(pot.size), span, rms(0.0, 0.0), rms(ox, oy), sx, sy)
