"""Classic peers, run on the same samples and read on the same output grid as tiltcan.

Every peer is driven at the gyro's samples (its receive timestamps, real dt); the
measurement it fuses is the newest accelerometer tilt (eq. 1, ``atan2(ax, ay)``) or
raw pendulum angle received up to that instant. A peer's estimate at an output time
is its state after the newest gyro sample at or before it (as the bank is read).

Configurations (the textbook ones, not tuned on the library):

* ``kf-accel`` / ``kf-pend``: the 2-state [angle, bias] Kalman filter of eq. (8)-(11)
  in its classic embedded form (Q_angle 0.001, Q_bias 0.003, R 0.03; deg, per
  second for Q), predicting at every gyro sample, updating at every new measurement.
* ``comp-accel`` / ``comp-pend``: complementary filter
  theta = a (theta + G dt) + (1 - a) z with a = tau / (tau + dt), tau = 0.5 s.
* ``madgwick-accel`` / ``madgwick-pend``: ``ahrs.filters.Madgwick`` (gain 0.033,
  the package's IMU default), gyro and accelerometer (or the pendulum as a
  pseudo-accelerometer g (sin phi, cos phi)) mapped to the sensor's x axis = the tilt
  axis; tilt = roll of the quaternion.
* ``mahony-accel`` / ``mahony-pend``: ``ahrs.filters.Mahony`` (k_P 1.0, k_I 0.3,
  the package's defaults), same mapping.
  Note: ahrs' ``updateIMU`` returns the quaternion unchanged when the gyro reads exactly
  zero (no accelerometer correction either); a simulated gyro never does.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

Q_ANGLE, Q_BIAS, R_MEASURE = 0.001, 0.003, 0.03  # the classic parameters
COMP_TAU_S = 0.5
G = 9.80665


def classic_kf(t: Array, gyro_dps: Array, z: Array, new_z: NDArray[np.bool_]) -> Array:
    """Eq. (8)-(11), classic form: predict per gyro sample, update when ``new_z``."""
    angle, bias = float(z[0]), 0.0
    p00, p01, p10, p11 = 0.0, 0.0, 0.0, 0.0
    out = np.empty(t.size)
    tl, gl, zl, nl = t.tolist(), gyro_dps.tolist(), z.tolist(), new_z.tolist()
    prev = tl[0]
    for i in range(len(tl)):
        dt = tl[i] - prev
        prev = tl[i]
        angle += dt * (gl[i] - bias)  # eq. 9
        p00 += dt * (dt * p11 - p01 - p10 + Q_ANGLE)  # P = F P F' + Q dt
        p01 -= dt * p11
        p10 -= dt * p11
        p11 += Q_BIAS * dt
        if nl[i]:
            s = p00 + R_MEASURE
            k0, k1 = p00 / s, p10 / s  # eq. 7
            y = zl[i] - angle  # eq. 6
            angle += k0 * y
            bias += k1 * y
            p00, p01, p10, p11 = p00 - k0 * p00, p01 - k0 * p01, p10 - k1 * p00, p11 - k1 * p01
        out[i] = angle
    return out


def complementary(t: Array, gyro_dps: Array, z: Array, tau: float = COMP_TAU_S) -> Array:
    out = np.empty(t.size)
    tl, gl, zl = t.tolist(), gyro_dps.tolist(), z.tolist()
    angle, prev = zl[0], tl[0]
    for i in range(len(tl)):
        dt = tl[i] - prev
        prev = tl[i]
        a = tau / (tau + dt)
        angle = a * (angle + gl[i] * dt) + (1.0 - a) * zl[i]
        out[i] = angle
    return out


def _roll_deg(q: Array) -> Array:
    w, x, y, zq = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.degrees(np.arctan2(2.0 * (w * x + y * zq), 1.0 - 2.0 * (x * x + y * y)))


def _imu_arrays(gyro_dps: Array, z_deg: Array) -> tuple[Array, Array]:
    """Gyro about x (rad/s) and a pseudo-accelerometer whose roll is z: (0, g sin z, g cos z)."""
    n = gyro_dps.size
    gyr = np.zeros((n, 3))
    gyr[:, 0] = np.radians(gyro_dps)
    zr = np.radians(z_deg)
    acc = np.zeros((n, 3))
    acc[:, 1], acc[:, 2] = G * np.sin(zr), G * np.cos(zr)
    return gyr, acc


def ahrs_filter(kind: str, t: Array, gyro_dps: Array, z_deg: Array) -> Array:
    """ahrs Madgwick or Mahony, stepped per gyro sample with its real dt; roll in deg."""
    from ahrs.filters import Madgwick, Mahony

    gyr, acc = _imu_arrays(gyro_dps, z_deg)
    f = Madgwick(frequency=1000.0) if kind == "madgwick" else Mahony(frequency=1000.0)
    step = f.updateIMU
    h = math.radians(z_deg[0]) / 2.0
    q = np.array([math.cos(h), math.sin(h), 0.0, 0.0])
    qs = np.empty((t.size, 4))
    dts = np.diff(t, prepend=t[0]).tolist()
    for i in range(t.size):
        if dts[i] > 0.0:
            q = step(q, gyr[i], acc[i], dt=dts[i])
        qs[i] = q
    return _roll_deg(qs)


def measurement_at(t_gyro: Array, t_z: Array, z: Array) -> tuple[Array, NDArray[np.bool_]]:
    """The newest measurement at each gyro time (zero-order hold) and whether it is new there."""
    idx = np.searchsorted(t_z, t_gyro, side="right") - 1
    valid = idx >= 0
    first = int(np.argmax(valid))
    idx = np.maximum(idx, 0)
    held = z[idx]
    new = np.zeros(t_gyro.size, dtype=bool)
    new[1:] = idx[1:] != idx[:-1]
    new &= valid
    held[~valid] = z[0]
    return held, new if first == 0 else new


PeerFn = Callable[[Array, Array, Array, NDArray[np.bool_]], Array]
PEERS: dict[str, tuple[str, PeerFn]] = {
    "kf-accel": ("accel", classic_kf),
    "kf-pend": ("pendulum", classic_kf),
    "comp-accel": ("accel", lambda t, g, z, n: complementary(t, g, z)),
    "comp-pend": ("pendulum", lambda t, g, z, n: complementary(t, g, z)),
    "madgwick-accel": ("accel", lambda t, g, z, n: ahrs_filter("madgwick", t, g, z)),
    "madgwick-pend": ("pendulum", lambda t, g, z, n: ahrs_filter("madgwick", t, g, z)),
    "mahony-accel": ("accel", lambda t, g, z, n: ahrs_filter("mahony", t, g, z)),
    "mahony-pend": ("pendulum", lambda t, g, z, n: ahrs_filter("mahony", t, g, z)),
}


def run_peers(result, t_out: Array, names: tuple[str, ...] = tuple(PEERS)) -> dict[str, Array]:
    """Every peer's estimate (deg) at the output times ``t_out`` for one SimResult."""
    tg, g = result.gyro_t, result.gyro_dps
    sources = {
        "accel": (result.accel_t, np.degrees(np.arctan2(result.accel_x, result.accel_y))),  # eq. 1
        "pendulum": (result.pendulum_t, result.pendulum_deg),
    }
    at = np.searchsorted(tg, t_out, side="right") - 1
    out: dict[str, Array] = {}
    for name in names:
        source, fn = PEERS[name]
        z, new = measurement_at(tg, *sources[source])
        est = fn(tg, g, z, new)
        vals = est[np.maximum(at, 0)]
        vals[at < 0] = np.nan
        out[name] = vals
    return out
