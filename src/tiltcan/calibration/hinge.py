"""The pendulum hinge's yaw misalignment from a log with stops (``tiltcan calibrate --hinge LOG``).

A hinge yawed by beta off the roll axis swings the pendulum by u = -atan(tan(beta) (-v')/g)
while the vehicle brakes or accelerates (docs/physics.md M1); the pendulum follows u through
its own dynamics (L y'' + K y' + y = u, the configured K = damping, L = inertia). On a log of
straight-line stops the body's own lean is what the gyro says it is, so

    phi(t) - int G dt  =  tan(beta) s(t) + theta_0 + b t,     s = LP(v'/g) in deg     (H1)

with b the gyro's bias. Linear least squares on 0.5 s means of (H1) (vibration averages out)
gives tan(beta), theta_0 and b; the fit's standard error is reported. v' is the least-squares
slope of VehicleSpeed over 0.2 s. A body pitching under braking adds g sin(p) to -v' (M2): the
identified beta is then the effective one, which is what the compensation needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tiltcan.calibration.data import CalibrationError, Segment
from tiltcan.estimation.settings import PendulumSettings

G = 9.80665
BLOCK_S = 0.5
SLOPE_S = 0.2
MIN_BRAKING_MS2 = 1.0  # the log must brake at least this hard ...
MIN_BRAKING_S = 3.0  # ... for this long in all
HINT = "record three or more stops from 10 m/s or more on a straight road with VehicleSpeed (e.g. " \
       "`tiltcan simulate --scenario stops`)"
Array = NDArray[np.float64]


@dataclass(frozen=True)
class HingeFit:
    hinge_yaw_deg: float
    sigma_deg: float  # the fit's standard error
    braking_s: float  # time spent braking harder than MIN_BRAKING_MS2
    max_decel_ms2: float
    blocks: int
    rms_before_deg: float  # residual of (H1) without / with the hinge term
    rms_after_deg: float


def _speed_slope(t: Array, v: Array) -> Array:
    """Least-squares slope of v over the SLOPE_S before each sample (centred on SLOPE_S / 2 back)."""
    out = np.zeros(t.size)
    start = np.searchsorted(t, t - SLOPE_S, side="left")
    ct = np.concatenate(([0.0], np.cumsum(t)))
    cv = np.concatenate(([0.0], np.cumsum(v)))
    ctt = np.concatenate(([0.0], np.cumsum(t * t)))
    ctv = np.concatenate(([0.0], np.cumsum(t * v)))
    n = np.arange(t.size) + 1 - start
    st, sv = ct[1:] - ct[start], cv[1:] - cv[start]
    stt, stv = ctt[1:] - ctt[start], ctv[1:] - ctv[start]
    den = n * stt - st * st
    ok = (n >= 3) & (den > 0)
    out[ok] = (n[ok] * stv[ok] - st[ok] * sv[ok]) / den[ok]
    return out


def _pendulum_lp(t: Array, u: Array, p: PendulumSettings) -> Array:
    """L y'' + K y' + y = u per actual dt (semi-implicit Euler, as the compensation runs it)."""
    y = np.empty(u.size)
    yv, yd = float(u[0]), 0.0
    k, l = p.damping, p.inertia
    for i, (h, ui) in enumerate(zip(np.diff(t, prepend=t[0]).tolist(), u.tolist())):
        if l > 0.0 and 0.0 < h < 0.05:
            yd += h * (ui - yv - k * yd) / l
            yv += h * yd
        elif not 0.0 < h < 0.05:
            yv, yd = ui, 0.0
        else:
            yv = ui
        y[i] = yv
    return y


def fit_hinge(seg: Segment, pendulum: PendulumSettings) -> HingeFit:
    """tan(beta) of (H1) by least squares; CalibrationError naming what the log lacks."""
    if seg.speed_t.size < 10:
        raise CalibrationError(f"{seg.name}: no VehicleSpeed frames: the hinge fit needs the wheel speed; {HINT}")
    for name, t in (("PendulumAngle", seg.pendulum_t), ("GyroRate", seg.gyro_t)):
        if t.size < 100:
            raise CalibrationError(f"{seg.name}: no usable {name} frames; {HINT}")
    dv = _speed_slope(seg.speed_t, seg.speed)
    dt_speed = np.diff(seg.speed_t, prepend=seg.speed_t[0])
    braking = float(np.sum(dt_speed[dv < -MIN_BRAKING_MS2]))
    if braking < MIN_BRAKING_S:
        raise CalibrationError(f"{seg.name}: braking harder than {MIN_BRAKING_MS2:g} m/s^2 for only {braking:.1f} s "
                               f"(need {MIN_BRAKING_S:g} s); {HINT}")
    t = seg.pendulum_t
    u = np.degrees(np.interp(t, seg.speed_t, dv) / G)  # tan(beta) = 1: the swing per unit tan(beta), deg
    s = _pendulum_lp(t, u, pendulum)
    gyro_int = np.concatenate(([0.0], np.cumsum(0.5 * (seg.gyro[1:] + seg.gyro[:-1]) * np.diff(seg.gyro_t))))
    y = seg.pendulum - np.interp(t, seg.gyro_t, gyro_int)
    edges = np.arange(t[0], t[-1], BLOCK_S)
    idx = np.searchsorted(t, edges)
    counts = np.diff(np.append(idx, t.size))
    keep = counts > 0
    def means(a: Array) -> Array:
        return np.add.reduceat(a, idx[keep]) / counts[keep]
    yb, sb, tb = means(y), means(s), means(t - t[0])
    A = np.column_stack([sb, np.ones(sb.size), tb])
    coef, *_ = np.linalg.lstsq(A, yb, rcond=None)
    resid = yb - A @ coef
    dof = max(yb.size - 3, 1)
    cov = np.linalg.inv(A.T @ A) * float(resid @ resid) / dof
    base, *_ = np.linalg.lstsq(A[:, 1:], yb, rcond=None)
    before = yb - A[:, 1:] @ base
    tan_beta = float(coef[0])
    sigma = math.degrees(math.sqrt(max(cov[0, 0], 0.0)) / (1.0 + tan_beta * tan_beta))
    return HingeFit(math.degrees(math.atan(tan_beta)), sigma, braking, float(-dv.min()), int(yb.size),
                    float(np.sqrt(np.mean(before**2))), float(np.sqrt(np.mean(resid**2))))
