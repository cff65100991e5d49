"""``adaptive``: the estimator of issue 10 -- the gyro-driven pendulum model, without
linearising in psi (:class:`NonlinearPendulum`), fused with the gyro by a 2-state
Kalman filter (eq. 8-11) whose measurement noise follows the measured innovation.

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

from tiltcan.estimation.algorithms import DEG, RAD
from tiltcan.estimation.kalman import FloatEngine
from tiltcan.estimation.pendulum_model import PendulumModel
from tiltcan.estimation.settings import AccelSettings, AdaptiveSettings, PendulumSettings, StillSettings
from tiltcan.estimation.stillness import StillFusion

_NAN = math.nan
_NINF = -math.inf
_sin = math.sin


class NonlinearPendulum:
    """The pendulum's swing psi from the gyro, without linearising (docs/physics.md).

    Normalised by m g l_p, with the pivot's acceleration from the body's rotation
    (J = l12 / g), the pivot otherwise at rest:

        L psi_dd = -sin psi + J theta_dd cos phi - J theta_d^2 sin phi - K (psi_d - theta_d)

    (eq. 18 plus the pivot terms; phi = theta - psi). With p = L psi_d - J theta_d cos phi
    the body's angular acceleration drops out (nothing is differentiated):

        psi_d = (p + J theta_d cos phi) / L
        p_d   = -sin psi - K (psi_d - theta_d) - J theta_d psi_d sin phi

    Heun's method per gyro sample, the rate linear in between, phi the newest encoder
    angle. Linearised it is :class:`PendulumModel`'s L psi_dd + K psi_d + psi = K theta_d + J theta_dd.

    In a turn (docs/physics.md, V4-V6) the specific force at the pivot points at the apparent
    vertical, tilted by ``beta`` (rad) from the vertical, with the magnitude ``fs`` = |f|/g
    = 1/cos(beta): the gravity term -sin psi becomes -fs sin(psi - beta), so the swing follows
    the apparent vertical through the pendulum's own dynamics (beta 0, fs 1: the terms above,
    to the last bit). Both are held from the newest pendulum sample, as phi is.
    """

    __slots__ = ("_k", "_l", "_j", "_klj", "psi", "_p", "_u", "_t", "started", "_trig", "beta", "fs")

    def __init__(self, pendulum: PendulumSettings) -> None:
        self.configure(pendulum)
        self.psi = self._p = self._u = self._t = 0.0
        self.beta, self.fs = 0.0, 1.0  # the apparent vertical (class docstring)
        self.started = False
        # (the encoder angle object cos/sin were computed for, cos phi, sin phi)
        self._trig: tuple[object, float, float] = (None, 1.0, 0.0)

    def configure(self, pendulum: PendulumSettings) -> None:
        self._k, self._l, self._j = pendulum.damping, pendulum.inertia, pendulum.lever
        self._klj = (self._k, self._l, self._j)  # one load per step

    def _f(self, psi: float, p: float, u: float, cphi: float, sphi: float) -> tuple[float, float]:
        """(psi_d, p_d) of the docstring's equations; :meth:`step` has it written out twice."""
        k, j = self._k, self._j
        psi_d = (p + j * u * cphi) / self._l
        return psi_d, -self.fs * math.sin(psi - self.beta) - k * (psi_d - u) - j * u * psi_d * sphi

    def step(self, t: float, rate_dps: float, phi_deg: float, restart: bool) -> None:
        u = rate_dps * DEG
        seen, cphi, sphi = self._trig
        if phi_deg is not seen:  # a new encoder sample (the same object is the same value): its cos, sin
            ph = 0.0 if phi_deg != phi_deg else phi_deg * DEG
            cphi, sphi = math.cos(ph), math.sin(ph)
            self._trig = (phi_deg, cphi, sphi)
        k, l, j = self._klj
        if restart or not self.started or l <= 0.0:
            fs, beta = self.fs, self.beta
            if fs == 1.0 and beta == 0.0:
                self.psi = math.asin(max(-1.0, min(1.0, k * u)))  # steady state for this rate
            else:  # ... about the apparent vertical
                self.psi = beta + math.asin(max(-1.0, min(1.0, k * u / fs)))
            self._p = -j * u * cphi
            self._u, self._t, self.started = u, t, True
            return
        h = t - self._t
        psi, p, u0 = self.psi, self._p, self._u
        fs, beta = self.fs, self.beta
        # Heun: _f at the start (rate u0) and at the Euler end point (rate u), written out
        ju0, ju = j * u0, j * u  # (j * u) * x, as j * u * x evaluates
        d1 = (p + ju0 * cphi) / l
        e1 = -fs * _sin(psi - beta) - k * (d1 - u0) - ju0 * d1 * sphi
        p1 = psi + h * d1
        d2 = (p + h * e1 + ju * cphi) / l
        e2 = -fs * _sin(p1 - beta) - k * (d2 - u) - ju * d2 * sphi
        psi = psi + 0.5 * h * (d1 + d2)
        if not -3.0 < psi < 3.0:  # over the top (or a non-finite input): restart at the steady state
            self.started = False
            self.step(t, rate_dps, phi_deg, True)
            return
        self.psi = psi
        self._p = p + 0.5 * h * (e1 + e2)
        self._u, self._t = u, t

    @property
    def psi_deg(self) -> float:
        return self.psi * RAD if self.started else math.nan


class AdaptiveTilt:
    """Call :meth:`on_gyro` per gyro sample (bias not removed), :meth:`on_measurement` per model sample."""

    def __init__(self, settings: AdaptiveSettings, pendulum: PendulumSettings,
                 still: StillSettings | None = None, accel: AccelSettings | None = None) -> None:
        self.engine = FloatEngine()
        self.still = StillFusion(still or StillSettings(), accel or AccelSettings())
        self.pmodel = PendulumModel(pendulum)
        self.nmodel = NonlinearPendulum(pendulum)
        # bound once: on_gyro calls them per gyro sample
        self._still_gyro, self._nstep, self._pstep = self.still.on_gyro, self.nmodel.step, self.pmodel.step
        self._phi = _NAN

        self.initialised = False
        self._gt = -math.inf
        self._gv = _NAN
        self._acc = 0.0
        self._acc_dt = 0.0
        self._next = -math.inf
        self._last_update = -math.inf
        self._s = 0.0  # innovation power, deg^2
        self.configure(settings)

    def configure(self, s: AdaptiveSettings, pendulum: PendulumSettings | None = None,
                  still: StillSettings | None = None, accel: AccelSettings | None = None) -> None:
        if still is not None or accel is not None:
            self.still.configure(still or self.still.s, accel or self.still.a)
        self._still_on = self.still.s.enabled
        if pendulum is not None:
            self.pmodel.configure(pendulum)
            self.nmodel.configure(pendulum)
        self._nonlinear = s.nonlinear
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
        # the per-sample path written out (bias_or_zero, kf_angle and _kf_gyro's usual case
        # inline): it runs at the gyro's rate, here and in the batch engine (estimation/batch/adaptive.py)
        if gap or self._gt == _NINF:
            self._kf_gyro(t, rate, gap)
        else:
            dt = t - self._gt
            self._acc += 0.5 * (self._gv + rate) * dt  # trapezoid
            self._acc_dt += dt
            self._gt, self._gv = t, rate
        e = self.engine
        init = self.initialised
        if self._nonlinear:
            self._nstep(t, rate - (e.b if init else 0.0), self._phi, gap)
        else:
            self._pstep(t, rate - (e.b if init else 0.0), gap)
        if self._still_on and init:
            # stillness ended: re-seed the filter from the still estimate -- but not across a gap,
            # which restarted the filter (inflated in _kf_gyro): nothing still carries over it
            if self._still_gyro(t, rate, e.b, e.P11, e.theta + self._acc - e.b * self._acc_dt, gap) and not gap:
                self._reseed()

    @property
    def uses_accel(self) -> bool:
        """False when :meth:`on_accel` does nothing (still fusion off, or no accelerometer calibration)."""
        return self._still_on and self.still.uses_accel

    def on_accel(self, ax: float, ay: float) -> None:
        """An accelerometer sample, m/s^2 (the still fusion's; the filter does not measure it)."""
        if self._still_on:
            self.still.on_accel(ax, ay)

    def _reseed(self) -> None:
        """Stillness ended: the filter continues from the still bias, and from the still estimate
        fused with its own by their variances (the still one's plus a creep of up to ``angle_tol``
        the gyro let through, which the still average cannot see)."""
        st = self.still.exit_state
        if st is None or self._gt == -math.inf:
            return
        theta, b, var, seconds = st
        self._flush()
        e = self.engine
        v_s = var + self.still.s.angle_tol ** 2
        v_k = e.P00
        k = v_k / (v_k + v_s)
        e.load(e.theta + k * (theta - e.theta), b, v_k * v_s / (v_k + v_s), 0.0,
               self._qg / seconds + self._qb * seconds)

    def on_pendulum(self, t: float, phi: float, beta: float = 0.0, stiffness: float = 1.0,
                    beta_lp: float = 0.0) -> None:
        """An encoder sample (deg); in a turn with the apparent vertical's tilt ``beta`` (rad),
        its stiffness |f|/g and LP(beta) (deg, V6) from :class:`~tiltcan.estimation.turn.TurnCompensation`:
        the nonlinear model swings about the apparent vertical, the linear one adds LP(beta)."""
        self._phi = phi
        nm = self.nmodel
        nm.beta, nm.fs = beta, stiffness
        if self._still_on:
            self.still.beta = beta
            self.still.on_pendulum(phi)
        if self._nonlinear:
            if not nm.started:
                return
            psi = nm.psi * RAD  # psi_deg
        else:
            psi = self.pmodel.psi_deg + beta_lp
            if psi != psi:
                return
        if self.initialised and t < self._next:  # between updates (on_measurement's usual exit)
            return
        self.on_measurement(t, phi + psi)

    def _kf_gyro(self, t: float, rate: float, gap: bool) -> None:
        if gap or self._gt == -math.inf:
            if self.initialised:
                self._flush()
                # a restart: the angle is unknown by the rotation during the gap, and the bias may
                # have moved with it (another sensor, a re-powered one): both as uncertain as at start
                self.engine.inflate(self._rmax * 100.0, self.settings.initial_bias**2)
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
    def kf_angle(self) -> float:
        """The Kalman filter's angle now (gyro integrated since its last update)."""
        if not self.initialised:
            return _NAN
        e = self.engine
        return e.theta + self._acc - e.b * self._acc_dt

    @property
    def angle(self) -> float:
        """TiltAngle: the still fusion's estimate while the body is still, else the filter's."""
        out = self.still.output  # nan unless still with an estimate
        return out if self._still_on and out == out else self.kf_angle

    @property
    def bias_or_zero(self) -> float:
        return self.engine.b if self.initialised else 0.0
