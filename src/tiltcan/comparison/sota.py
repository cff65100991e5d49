"""State-of-the-art peers: VQF (Laidig & Seel 2023) and xio's Fusion AHRS, with their documented defaults.

Both run on the same samples as tiltcan and the classic peers (:mod:`tiltcan.comparison.peers`):
stepped at every gyro sample, fed the newest measurement received up to it, read on the same
output grid. Each is fed in two ways:

* ``*-accel``: the accelerometer as it reads, the body-plane specific force (ax, ay) mapped to
  the sensor's (y, z) with the tilt axis = x, *with its magnitude* (both libraries use the norm:
  VQF's rest detection, Fusion's acceleration rejection when enabled);
* ``*-pend``: the pendulum as a pseudo-accelerometer, g along the pendulum: (0, g sin p, g cos p).

The tilt is the roll of the 6-D quaternion (atan2 of its gravity direction, as
:func:`tiltcan.comparison.peers._roll_deg`).

* ``vqf-*``: ``vqf.VQF(gyrTs)`` with every parameter at its default (tauAcc 3 s, rest detection
  and rest + motion gyro bias estimation on), ``updateBatch`` at the gyro's mean period.
* ``fusion-*``: ``imufusion.Bias`` then ``imufusion.Ahrs``, the pipeline of Fusion's README
  (run-time gyro offset, then the AHRS), every setting at its default (gain 0.5, acceleration
  and magnetic rejection off, 3 s start-up ramp; Bias: stationary below 3 deg/s for 3 s) except
  ``sample_rate``, set to the gyro's rate; a sample whose period differs from it by over 1 %
  gets its own ``set_sample_period``. Gyro in deg/s, accelerometer in g, as the package asks.

Both are in the ``peers`` extra (``pip install tiltcan[peers]``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from tiltcan.comparison.peers import G, _roll_deg, measurement_at

Array = NDArray[np.float64]


def _imu(gyro_dps: Array, ay: Array, az: Array) -> tuple[Array, Array]:
    """Gyro about x (deg/s) and an accelerometer (0, ay, az) as (N, 3) contiguous arrays."""
    n = gyro_dps.size
    gyr = np.zeros((n, 3))
    gyr[:, 0] = gyro_dps
    acc = np.zeros((n, 3))
    acc[:, 1], acc[:, 2] = ay, az
    return gyr, acc


def vqf_roll(t: Array, gyro_dps: Array, ay: Array, az: Array) -> Array:
    """VQF with its defaults at the gyro's mean period; roll, deg, after each sample."""
    from vqf import VQF

    ts = float(np.median(np.diff(t))) if t.size > 1 else 0.001
    gyr, acc = _imu(gyro_dps, ay, az)
    out = VQF(ts).updateBatch(np.ascontiguousarray(np.radians(gyr)), np.ascontiguousarray(acc))
    return _roll_deg(out["quat6D"])


def fusion_roll(t: Array, gyro_dps: Array, ay: Array, az: Array) -> Array:
    """Fusion's Bias + Ahrs with their defaults (sample rate: the gyro's); roll, deg."""
    import imufusion

    period = float(np.median(np.diff(t))) if t.size > 1 else 0.001
    rate = 1.0 / period
    ahrs = imufusion.Ahrs()
    settings = imufusion.AhrsSettings()
    settings.sample_rate = rate
    ahrs.set_settings(settings)
    bias = imufusion.Bias()
    bias_settings = imufusion.BiasSettings()
    bias_settings.sample_rate = rate
    bias.set_settings(bias_settings)
    gyr, acc = _imu(gyro_dps, ay / G, az / G)
    dts = np.diff(t, prepend=t[0])  # the first sample only starts the clock (as the classic peers)
    odd = np.abs(dts - period) > 0.01 * period
    qs = np.empty((t.size, 4))
    update, offset, quat = ahrs.update_no_magnetometer, bias.update, ahrs.get_quaternion
    for i in range(t.size):
        if odd[i]:
            if dts[i] <= 0.0:
                qs[i] = quat()
                continue
            ahrs.set_sample_period(float(dts[i]))
        elif i and odd[i - 1]:
            ahrs.set_sample_period(period)
        update(offset(gyr[i]), acc[i])
        qs[i] = quat()
    return _roll_deg(qs)


PeerFn = Callable[[Array, Array, Array, Array], Array]
PEERS: dict[str, tuple[str, PeerFn]] = {
    "vqf-accel": ("accel", vqf_roll),
    "vqf-pend": ("pendulum", vqf_roll),
    "fusion-accel": ("accel", fusion_roll),
    "fusion-pend": ("pendulum", fusion_roll),
}


def feeds(result) -> dict[str, tuple[Array, Array, Array]]:
    """(receive t, ay, az) of each feed: the accelerometer as it reads, g along the pendulum."""
    p = np.radians(result.pendulum_deg)
    return {"accel": (result.accel_t, result.accel_x, result.accel_y),
            "pendulum": (result.pendulum_t, G * np.sin(p), G * np.cos(p))}


def run_peers(result, t_out: Array, names: tuple[str, ...] = tuple(PEERS)) -> dict[str, Array]:
    """Every state-of-the-art peer's estimate (deg) at the output times ``t_out`` for one SimResult."""
    tg, g = result.gyro_t, result.gyro_dps
    sources = feeds(result)
    at = np.searchsorted(tg, t_out, side="right") - 1
    out: dict[str, Array] = {}
    for name in names:
        source, fn = PEERS[name]
        t_z, ay, az = sources[source]
        held_y, _ = measurement_at(tg, t_z, ay)
        held_z, _ = measurement_at(tg, t_z, az)
        est = fn(tg, g, held_y, held_z)
        vals = est[np.maximum(at, 0)]
        vals[at < 0] = np.nan
        out[name] = vals
    return out
