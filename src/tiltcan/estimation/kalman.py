"""The 2-state [angle, gyro bias] Kalman filter of eq. (8)-(11), with filterpy.

State (deg, deg/s) and model, with dt the real time between updates::

    x = [theta, b]                                    (8)
    x_k = F x_{k-1} + B u,  u = gyro rate             (9)
    z   = H x                                         (10)
    F = [[1, -dt], [0, 1]],  B = [dt, 0],  H = [1, 0]  (11)

Process noise: gyro white noise of density q_g = gyro_noise^2 and a bias random
walk of strength q_b = bias_walk^2, integrated exactly over dt::

    Q = [[q_g dt + q_b dt^3/3, -q_b dt^2/2],
         [-q_b dt^2/2,          q_b dt     ]]

R = measurement_noise^2. The measurement is whichever estimator the settings
name (accelerometer, pendulum, Algorithm 1/2/3, gyro-driven pendulum model).

Cost: filterpy's predict + update is ~13 us, too much to run on every 1 kHz
gyro sample. The filter therefore runs predict/update once per measurement:
between measurements the gyro is integrated in plain floats (trapezoid between
samples) and the predict uses F(dt), B(dt), Q(dt) over the whole interval with u
= the interval's mean rate. F(dt1) F(dt2) = F(dt1 + dt2) and Q above is the exact
discretisation of the continuous model, so this is exact for the mean and the
covariance given the integrated gyro; it is not an approximation of the
per-sample filter. The measurement, taken at its own timestamp, is moved to the
state's time (the last gyro sample) with the current bias-corrected rate.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from tiltcan.estimation.settings import KalmanSettings

_NAN = math.nan


class TiltKalman:
    """Angle + bias filter: call :meth:`on_gyro` per gyro sample, :meth:`on_measurement` per measurement."""

    def __init__(self, settings: KalmanSettings) -> None:
        kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        kf.inv = np.reciprocal  # S is 1x1: its inverse is its reciprocal (filterpy's documented hook)
        kf.H = np.array([[1.0, 0.0]])  # eq. 11
        kf.F = np.eye(2)  # F, B, Q: the entries that depend on dt are set per predict (_flush)
        kf.B = np.zeros((2, 1))
        kf.Q = np.zeros((2, 2))
        self.kf = kf
        self.initialised = False
        self._gt = -math.inf  # time of the last gyro sample = time of the propagated mean
        self._gv = _NAN  # last gyro rate, deg/s
        self._acc = 0.0  # integral of the gyro since the last predict, deg
        self._acc_dt = 0.0  # time since the last predict, s
        self._next_update = -math.inf
        self.configure(settings)

    def configure(self, settings: KalmanSettings) -> None:
        """New noise parameters; the state and its covariance are kept."""
        self.settings = settings
        self._qg = settings.gyro_noise**2
        self._qb = settings.bias_walk**2
        self.kf.R = np.array([[settings.measurement_noise**2]])  # R
        self._period = 1.0 / settings.update_hz if settings.update_hz > 0.0 else 0.0

    def reset(self) -> None:
        self.initialised = False
        self._gt = -math.inf
        self._gv = _NAN
        self._acc = self._acc_dt = 0.0
        self._next_update = -math.inf

    # -- inputs -----------------------------------------------------------------

    def on_gyro(self, t: float, rate: float, gap: bool) -> None:
        """One gyro sample (deg/s). ``gap``: the gyro returns after a timeout (or starts)."""
        if gap or self._gt == -math.inf:
            if self.initialised:
                self._flush()
                # the angle is unknown by the rotation during the gap: let the next
                # measurements re-anchor it; the bias estimate is kept
                self.kf.P[0, 0] += self.settings.measurement_noise**2 * 100.0
                self.kf.P[0, 1] = self.kf.P[1, 0] = 0.0
            self._gt, self._gv = t, rate
            return
        dt = t - self._gt
        self._acc += 0.5 * (self._gv + rate) * dt  # trapezoid between gyro samples
        self._acc_dt += dt
        self._gt, self._gv = t, rate

    def on_measurement(self, t: float, z: float) -> None:
        """One measurement of the angle (deg) taken at time ``t``."""
        if self._gt == -math.inf or z != z:
            return  # no gyro yet (the filter needs it) or no measurement
        kf = self.kf
        if not self.initialised:
            kf.x = np.array([[z], [0.0]])
            kf.P = np.array([[self.settings.measurement_noise**2, 0.0], [0.0, self.settings.initial_bias**2]])
            self._acc = self._acc_dt = 0.0
            self.initialised = True
            self._next_update = t + self._period
            return
        if self._period and t < self._next_update:
            return
        self._next_update = max(self._next_update + self._period, t) if self._period else t
        self._flush()
        b = float(kf.x[1, 0])
        z_aligned = z + (self._gv - b) * (self._gt - t)  # measurement moved to the state's time
        kf.update(z_aligned)  # eq. 6-8: y = z - H x, K = P H' / (H P H' + R)

    def _flush(self) -> None:
        """Predict over the interval integrated since the last predict (eq. 9, 4)."""
        dt = self._acc_dt
        if dt <= 0.0:
            return
        kf = self.kf
        qg, qb = self._qg, self._qb
        # F, B, Q written in place (filterpy reads them at each predict): no new arrays per step
        F, B, Q = kf.F, kf.B, kf.Q
        F[0, 1] = -dt  # F = [[1, -dt], [0, 1]], eq. 11
        B[0, 0] = dt  # B = [dt, 0], eq. 11
        Q[0, 0] = qg * dt + qb * dt**3 / 3.0  # Q, exact discretisation
        Q[0, 1] = Q[1, 0] = -qb * dt * dt / 2.0
        Q[1, 1] = qb * dt
        kf.predict(u=self._acc / dt)  # x = F x + B u (eq. 9), P = F P F' + Q (eq. 4)
        self._acc = self._acc_dt = 0.0

    # -- outputs ----------------------------------------------------------------

    @property
    def angle(self) -> float:
        """Current angle estimate at the last gyro sample, deg (nan before initialisation)."""
        if not self.initialised:
            return _NAN
        x = self.kf.x
        return float(x[0, 0]) + self._acc - float(x[1, 0]) * self._acc_dt

    @property
    def bias(self) -> float:
        """Gyro bias estimate, deg/s (nan before initialisation)."""
        if not self.initialised:
            return _NAN
        return float(self.kf.x[1, 0])

    @property
    def bias_or_zero(self) -> float:
        return float(self.kf.x[1, 0]) if self.initialised else 0.0
