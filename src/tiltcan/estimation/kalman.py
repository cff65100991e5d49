"""The 2-state [angle, gyro bias] Kalman filter of eq. (8)-(11).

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

Two engines run the same equations (``kalman.engine``): ``floats`` writes them out
for the 2x2 case in plain floats (eq. numbers beside each line), ``filterpy`` hands
F, B, Q, H, R to filterpy's ``KalmanFilter`` -- the reference, kept selectable and
checked against the float engine in the tests (x and P to 1e-9). The float engine
is the default because numpy's per-call overhead dominates 2x2 algebra: filterpy's
predict + update costs 20 us back to back and ~300 us right after the live loop
wakes up on this machine (0.02 of a core at 50 Hz), the floats 1.1 us
(benchmarks/bench_estimation.py, docs/benchmarks.md).

Either way predict/update run once per measurement, not per 1 kHz gyro sample:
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

from tiltcan.estimation.settings import KALMAN_ENGINES, KalmanSettings

_NAN = math.nan


class FloatEngine:
    """x = [theta, b] and the symmetric P as plain floats; H = [1, 0] and scalar R built in."""

    __slots__ = ("theta", "b", "P00", "P01", "P11")

    def __init__(self) -> None:
        self.theta = self.b = 0.0  # x, eq. 8
        self.P00 = self.P01 = self.P11 = 0.0  # P (P10 = P01)

    def load(self, theta: float, b: float, p00: float, p01: float, p11: float) -> None:
        self.theta, self.b = theta, b
        self.P00, self.P01, self.P11 = p00, p01, p11

    def state(self) -> tuple[float, float, float, float, float]:
        return self.theta, self.b, self.P00, self.P01, self.P11

    def inflate(self, p00_add: float, p11_add: float = 0.0) -> None:
        """Angle uncertainty up by ``p00_add`` (and the bias's by ``p11_add``), their correlation dropped."""
        self.P00 += p00_add
        self.P01 = 0.0
        self.P11 += p11_add

    def predict(self, dt: float, u: float, q00: float, q01: float, q11: float) -> None:
        """x = F x + B u (eq. 9), P = F P F' + Q (eq. 4), with F = [[1, -dt], [0, 1]], B = [dt, 0] (eq. 11)."""
        self.theta += dt * (u - self.b)  # eq. 9
        p01, p11 = self.P01, self.P11
        self.P00 += -2.0 * dt * p01 + dt * dt * p11 + q00  # eq. 4, (F P F')_00 + Q_00
        self.P01 = p01 - dt * p11 + q01  # eq. 4, (F P F')_01 + Q_01
        self.P11 = p11 + q11  # eq. 4

    def update(self, z: float, r: float) -> None:
        """y = z - H x, S = H P H' + R, K = P H' / S (eq. 6-7); x += K y; P = (I - K H) P (I - K H)' + K R K'."""
        p00, p01, p11 = self.P00, self.P01, self.P11
        y = z - self.theta  # eq. 6, H = [1, 0]
        s = p00 + r  # S = H P H' + R
        k0, k1 = p00 / s, p01 / s  # K = P H' S^-1, eq. 7
        self.theta += k0 * y  # eq. 8
        self.b += k1 * y
        a = 1.0 - k0  # I - K H = [[a, 0], [-k1, 1]]; Joseph form, as filterpy
        self.P00 = a * a * p00 + k0 * k0 * r
        self.P01 = a * (p01 - k1 * p00) + k0 * k1 * r
        self.P11 = p11 - 2.0 * k1 * p01 + k1 * k1 * (p00 + r)

    @property
    def x(self) -> np.ndarray:
        return np.array([[self.theta], [self.b]])

    @property
    def P(self) -> np.ndarray:
        return np.array([[self.P00, self.P01], [self.P01, self.P11]])


class FilterpyEngine:
    """The same filter run by filterpy's ``KalmanFilter`` (the reference engine)."""

    def __init__(self) -> None:
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        kf.inv = np.reciprocal  # S is 1x1: its inverse is its reciprocal (filterpy's documented hook)
        kf.H = np.array([[1.0, 0.0]])  # eq. 11
        kf.F = np.eye(2)  # F, B, Q: the entries that depend on dt are set per predict
        kf.B = np.zeros((2, 1))
        kf.Q = np.zeros((2, 2))
        kf.R = np.zeros((1, 1))
        self.kf = kf
        self.theta = self.b = 0.0

    def load(self, theta: float, b: float, p00: float, p01: float, p11: float) -> None:
        self.kf.x = np.array([[theta], [b]])
        self.kf.P = np.array([[p00, p01], [p01, p11]])
        self._read()

    def state(self) -> tuple[float, float, float, float, float]:
        P = self.kf.P
        return self.theta, self.b, float(P[0, 0]), float(P[0, 1]), float(P[1, 1])

    def inflate(self, p00_add: float, p11_add: float = 0.0) -> None:
        P = self.kf.P
        P[0, 0] += p00_add
        P[0, 1] = P[1, 0] = 0.0
        P[1, 1] += p11_add

    def predict(self, dt: float, u: float, q00: float, q01: float, q11: float) -> None:
        kf = self.kf
        F, B, Q = kf.F, kf.B, kf.Q
        F[0, 1] = -dt  # F = [[1, -dt], [0, 1]], eq. 11
        B[0, 0] = dt  # B = [dt, 0], eq. 11
        Q[0, 0], Q[0, 1], Q[1, 0], Q[1, 1] = q00, q01, q01, q11
        kf.predict(u=u)  # x = F x + B u (eq. 9), P = F P F' + Q (eq. 4)
        self._read()

    def update(self, z: float, r: float) -> None:
        self.kf.R[0, 0] = r
        self.kf.update(z)  # eq. 6-8
        self._read()

    def _read(self) -> None:
        x = self.kf.x
        self.theta, self.b = float(x[0, 0]), float(x[1, 0])

    @property
    def x(self) -> np.ndarray:
        return self.kf.x

    @property
    def P(self) -> np.ndarray:
        return self.kf.P


_ENGINES = {"floats": FloatEngine, "filterpy": FilterpyEngine}


class TiltKalman:
    """Angle + bias filter: call :meth:`on_gyro` per gyro sample, :meth:`on_measurement` per measurement."""

    def __init__(self, settings: KalmanSettings) -> None:
        self.engine: FloatEngine | FilterpyEngine = FloatEngine()
        self.initialised = False
        self._gt = -math.inf  # time of the last gyro sample = time of the propagated mean
        self._gv = _NAN  # last gyro rate, deg/s
        self._acc = 0.0  # integral of the gyro since the last predict, deg
        self._acc_dt = 0.0  # time since the last predict, s
        self._next_update = -math.inf
        self.configure(settings)

    def configure(self, settings: KalmanSettings) -> None:
        """New noise parameters (and engine); the state and its covariance are kept."""
        if settings.engine not in KALMAN_ENGINES:
            raise ValueError(f"unknown Kalman engine {settings.engine!r} (known: {', '.join(KALMAN_ENGINES)})")
        if not isinstance(self.engine, _ENGINES[settings.engine]):
            state = self.engine.state()
            self.engine = _ENGINES[settings.engine]()
            self.engine.load(*state)
        self.settings = settings
        self._qg = settings.gyro_noise**2
        self._qb = settings.bias_walk**2
        self._r = settings.measurement_noise**2  # R
        self._period = 1.0 / settings.update_hz if settings.update_hz > 0.0 else 0.0

    # -- inputs -----------------------------------------------------------------

    def on_gyro(self, t: float, rate: float, gap: bool) -> None:
        """One gyro sample (deg/s). ``gap``: the gyro returns after a timeout (or starts)."""
        if gap or self._gt == -math.inf:
            if self.initialised:
                self._flush()
                # the angle is unknown by the rotation during the gap: let the next
                # measurements re-anchor it; the bias estimate is kept
                self.engine.inflate(self._r * 100.0)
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
        if not self.initialised:
            self.engine.load(z, 0.0, self._r, 0.0, self.settings.initial_bias**2)
            self._acc = self._acc_dt = 0.0
            self.initialised = True
            self._next_update = t + self._period
            return
        if self._period and t < self._next_update:
            return
        self._next_update = max(self._next_update + self._period, t) if self._period else t
        self._flush()
        engine = self.engine
        z_aligned = z + (self._gv - engine.b) * (self._gt - t)  # measurement moved to the state's time
        engine.update(z_aligned, self._r)  # eq. 6-8

    def _flush(self) -> None:
        """Predict over the interval integrated since the last predict (eq. 9, 4)."""
        dt = self._acc_dt
        if dt <= 0.0:
            return
        qg, qb = self._qg, self._qb
        # Q: gyro white noise and bias random walk integrated exactly over dt
        self.engine.predict(dt, self._acc / dt, qg * dt + qb * dt**3 / 3.0, -qb * dt * dt / 2.0, qb * dt)
        self._acc = self._acc_dt = 0.0

    # -- outputs ----------------------------------------------------------------

    @property
    def x(self) -> np.ndarray:
        """The state [theta, b] as of the last predict/update (2x1, for tests and diagnostics)."""
        return self.engine.x

    @property
    def P(self) -> np.ndarray:
        """Its covariance (2x2)."""
        return self.engine.P

    @property
    def angle(self) -> float:
        """Current angle estimate at the last gyro sample, deg (nan before initialisation)."""
        if not self.initialised:
            return _NAN
        e = self.engine
        return e.theta + self._acc - e.b * self._acc_dt

    @property
    def bias(self) -> float:
        """Gyro bias estimate, deg/s (nan before initialisation)."""
        if not self.initialised:
            return _NAN
        return self.engine.b

    @property
    def bias_or_zero(self) -> float:
        return self.engine.b if self.initialised else 0.0
