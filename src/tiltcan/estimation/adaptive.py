"""``adaptive``: the primary estimator of issue 10 -- the gyro-driven pendulum model fused
with the gyro by a 2-state Kalman filter (eq. 8-11) whose measurement noise follows
the measured innovation.

State x = [theta, b] as in eq. (8); prediction by the gyro (eq. 9, 11), exactly as
``kalman`` (the same float engine, the gyro integrated between updates). The
measurement is the gyro-driven pendulum model's theta = phi + psi_model
(docs/estimators.md). What adapts is R:

    s_k = (1 - a) s_{k-1} + a y_k^2       (innovation power, a = dt / innovation_tau)
    R_k = clip(gain * s_k, r_min^2, r_max^2)

The model's error is what the innovation measures: small when the pendulum follows
the model (still, slow lean, clean steps), large when vibration swings it or the
motion drives it where the linear model is wrong (through the resonance, friction
stick-slip). A large innovation means the measurement is noisy *now*, so the filter
leans on the gyro for longer; a small one lets the pendulum re-anchor it quickly.
"""

from __future__ import annotations

import math

from tiltcan.estimation.kalman import FloatEngine
from tiltcan.estimation.settings import AdaptiveSettings

_NAN = math.nan


class AdaptiveTilt:
    """Call :meth:`on_gyro` per gyro sample (bias not removed), :meth:`on_measurement` per model sample."""

    def __init__(self, settings: AdaptiveSettings) -> None:
        self.engine = FloatEngine()
        self.initialised = False
        self._gt = -math.inf
        self._gv = _NAN
        self._acc = 0.0
        self._acc_dt = 0.0
        self._next = -math.inf
        self._last_update = -math.inf
        self._s = 0.0  # innovation power, deg^2
        self.configure(settings)

    def configure(self, s: AdaptiveSettings) -> None:
        self.settings = s
        self._qg = s.gyro_noise**2
        self._qb = s.bias_walk**2
        self._rmin = s.r_min**2
        self._rmax = s.r_max**2
        self._gain = s.gain
        self._tau = s.innovation_tau
        self._period = 1.0 / s.update_hz

    @property
    def r(self) -> float:
        """The measurement variance in use now, deg^2."""
        return min(max(self._gain * self._s, self._rmin), self._rmax)

    def on_gyro(self, t: float, rate: float, gap: bool) -> None:
        if gap or self._gt == -math.inf:
            if self.initialised:
                self._flush()
                self.engine.inflate(self._rmax * 100.0)
            self._gt, self._gv = t, rate
            return
        dt = t - self._gt
        self._acc += 0.5 * (self._gv + rate) * dt  # trapezoid
        self._acc_dt += dt
        self._gt, self._gv = t, rate

    def on_measurement(self, t: float, z: float) -> None:
        if self._gt == -math.inf or z != z:
            return
        if not self.initialised:
            self.engine.load(z, 0.0, self._rmax, 0.0, self.settings.initial_bias**2)
            self._acc = self._acc_dt = 0.0
            self.initialised = True
            self._s = self._rmax / max(self._gain, 1e-12)
            self._next = self._last_update = t
            return
        if t < self._next:
            return
        self._next = max(self._next + self._period, t)
        self._flush()
        e = self.engine
        z_aligned = z + (self._gv - e.b) * (self._gt - t)  # moved to the state's time
        y = z_aligned - e.theta  # eq. 6
        a = min(1.0, (t - self._last_update) / self._tau)
        self._last_update = t
        self._s += a * (y * y - self._s)  # innovation power
        e.update(z_aligned, self.r)  # eq. 6-8

    def _flush(self) -> None:
        dt = self._acc_dt
        if dt <= 0.0:
            return
        qg, qb = self._qg, self._qb
        self.engine.predict(dt, self._acc / dt, qg * dt + qb * dt**3 / 3.0, -qb * dt * dt / 2.0, qb * dt)  # eq. 9, 4
        self._acc = self._acc_dt = 0.0

    @property
    def angle(self) -> float:
        if not self.initialised:
            return _NAN
        e = self.engine
        return e.theta + self._acc - e.b * self._acc_dt

    @property
    def bias_or_zero(self) -> float:
        return self.engine.b if self.initialised else 0.0
