"""Turn compensation: the apparent vertical from VehicleSpeed x YawRate (docs/physics.md, V1-V6).

In a turn the specific force at the pendulum's pivot P2 is tilted from the world vertical
by the apparent-vertical angle

    beta = atan(v r / g - J r^2 sin theta),   r = YawRate / cos(theta),  J = l12 / g     (V5)

(the yaw gyro on the leaned body sees the turn rate r times cos(theta)). theta here is
the compensator's own lean estimate, from its inputs alone: the encoder angle phi (the tilt
against the apparent vertical, theta - beta, plus the swing) low-passed over ``_LEAN_TAU_S``,
plus the beta of the previous pendulum sample. It depends on no estimator, so every primary
gets the same beta, and the batch engine computes it ahead of the estimators (its error
enters only through cos/sin: a 1 deg error moves beta by ~0.1 deg at 19 deg of lean, and
the low-passed phi is within a few hundredths of a degree of theta - beta). The pendulum,
the accelerometer and every estimator built on them measure the tilt against that
direction, theta - beta. Linearised about the apparent vertical, the pendulum's
equation gives (V6)

    theta = phi + psi_model + LP(beta),   LP: L y'' + K y' + s y = s beta,  s = 1/cos(beta)

i.e. the pendulum follows the apparent vertical through its own second-order dynamics
(K = damping, L = inertia, s = |f|/g its stiffness in the turn), so the correction of
the gyro-driven model is beta low-passed by those dynamics, and the correction of the
accelerometer (no dynamics) and of Algorithms 1-3 (which invert the dynamics) is beta
itself. Nothing is differentiated.

Plausibility (each counted, each turns compensation off for ``hold_s``): a yaw rate at
the gyro's full scale (spinning or saturated), a wheel speed changing faster than any
vehicle can (slip, lock), a centripetal v r beyond tyre grip, and the accelerometer's
1 s mean |f| disagreeing with sqrt(g^2 + (v r)^2) (a speed or yaw rate wrong by a scale).
"""

from __future__ import annotations

import math
from collections import deque

from tiltcan.estimation.algorithms import DEG, RAD
from tiltcan.estimation.settings import PendulumSettings, TurnSettings

G = 9.80665  # m/s^2
_MAX_COS_TILT = math.cos(math.radians(70.0))  # r = YawRate / cos(theta): limit the division
_SLOPE_WINDOW_S = 0.2  # speed slope (for the lag) over this much history
_FORCE_TAU_S = 2.0  # time constant of the |f| consistency means
_FORCE_PERSIST_S = 0.5  # a mismatch must last this long to count
_STRAIGHT_ACCEL = 0.7  # m/s^2: below this centripetal |f| ~ g (within 0.025 m/s^2): learn the reference
_G_REF_TAU_S = 5.0
_STANDSTILL_S = 0.5  # speed 0 for this long: the yaw rate is its bias
_LEAN_TAU_S = 0.1  # the encoder angle's low-pass for the lean estimate (module docstring)


class _SecondOrderLP:
    """L y'' + K y' + s y = s u, trapezoidal rule per actual dt, u linear between samples."""

    __slots__ = ("k", "l", "y", "z", "u", "t", "started")

    def __init__(self, k: float, l: float) -> None:
        self.k, self.l = k, l
        self.y = self.z = self.u = 0.0
        self.t = -math.inf
        self.started = False

    def step(self, t: float, u: float, s: float) -> float:
        if not self.started:
            self.y, self.z, self.u, self.t, self.started = u, 0.0, u, t, True
            return u
        h = t - self.t
        if h <= 0.0:
            return self.y
        k, l = self.k, self.l
        a = 0.25 * h * h * s + 0.5 * h * k
        d = l + a
        if d <= 0.0:
            self.y, self.z = u, 0.0
        else:
            zn = (l * self.z + 0.5 * h * s * (self.u + u) - h * s * self.y - a * self.z) / d
            self.y += 0.5 * h * (self.z + zn)
            self.z = zn
        self.u, self.t = u, t
        return self.y


class TurnCompensation:
    """Apparent-vertical angle beta (deg) and its pendulum-filtered twin, from speed and yaw rate."""

    def __init__(self, settings: TurnSettings, pendulum: PendulumSettings) -> None:
        self.counts = {"yaw_saturated": 0, "speed_rate": 0, "lateral_accel": 0, "force_mismatch": 0}
        self._speeds: deque[tuple[float, float]] = deque()
        self._v_t = self._r_t = -math.inf
        self._v = self._r = math.nan
        self._slope = 0.0
        self._hold_until = -math.inf
        self._fx = self._fy = math.nan  # 1 s means of the accelerometer
        self._a_t = -math.inf
        self._pred = math.nan  # 2 s mean of |v r|
        self._pred_t = -math.inf
        self._g_ref = G  # |f| on the straight: gravity as this accelerometer measures it
        self._a_start = -math.inf
        self._mismatch_since = math.nan  # the |f| check's verdict changing since
        self._force_bad = False
        self._still_since = math.nan  # speed 0 since (standstill: learn the yaw bias)
        self._yaw_sum = 0.0
        self._yaw_n = 0
        self.yaw_bias = 0.0  # deg/s, the mean yaw rate over the last standstill
        self.beta = 0.0  # deg, 0 while inactive
        self.beta_lp = 0.0
        self.beta_rad = 0.0  # beta in rad, and the stiffness s = |f|/g = 1/cos(beta) (V6)
        self.stiffness = 1.0
        self._phi_lp = math.nan  # the encoder angle low-passed (nan: restart at the next sample)
        self._phi_t = -math.inf
        self.active = False
        self.configure(settings, pendulum)

    def configure(self, settings: TurnSettings, pendulum: PendulumSettings) -> None:
        self.settings = settings
        self._j = pendulum.lever
        self._lp = _SecondOrderLP(pendulum.damping, pendulum.inertia)

    # -- inputs -----------------------------------------------------------------

    def _implausible(self, t: float, reason: str) -> None:
        self.counts[reason] += 1
        self._hold_until = t + self.settings.hold_s

    def on_speed(self, t: float, v: float) -> None:
        if not (t > self._v_t and math.isfinite(v)):
            return
        s = self.settings
        if not (self._v_t > -math.inf and t - self._v_t <= s.stale_s):
            self._speeds.clear()
        speeds = self._speeds
        speeds.append((t, v))
        while speeds[0][0] < t - _SLOPE_WINDOW_S:
            speeds.popleft()
        t0, v0 = speeds[0]
        self._slope = (v - v0) / (t - t0) if t > t0 else 0.0
        # the slope over >= 0.1 s (receive-time jitter bunches frames: no rate from two of them);
        # a wheel speed leaving or reaching its floor (0: too few tooth edges) jumps: not a slip
        if t - t0 >= 0.5 * _SLOPE_WINDOW_S and abs(self._slope) > s.max_speed_rate and v > 0.0 and v0 > 0.0:
            self._implausible(t, "speed_rate")
        self._v_t, self._v = t, v
        if v > 0.0:
            self._still_since = math.nan
            self._yaw_sum, self._yaw_n = 0.0, 0
        elif self._still_since != self._still_since:
            self._still_since = t

    def on_yaw(self, t: float, yaw_dps: float) -> None:
        if not (t > self._r_t and math.isfinite(yaw_dps)):
            return
        if abs(yaw_dps) >= self.settings.yaw_full_scale:
            self._implausible(t, "yaw_saturated")
        self._r_t, self._r = t, yaw_dps
        still = self._still_since
        if still == still and t - still >= _STANDSTILL_S and t - self._v_t <= self.settings.stale_s:
            self._yaw_sum += yaw_dps  # standing still: the yaw gyro reads its bias
            self._yaw_n += 1
            self.yaw_bias = self._yaw_sum / self._yaw_n

    def on_accel(self, t: float, ax: float, ay: float) -> None:
        """Accelerometer sample (m/s^2), for the |f| consistency check."""
        if self.settings.max_force_mismatch <= 0.0 or not t > self._a_t:
            return
        if self._a_t == -math.inf or t - self._a_t > self.settings.stale_s:
            self._fx, self._fy = ax, ay
            self._a_start = t
        else:  # a plain mean over the first tau, then exponential
            dt = t - self._a_t
            w = min(dt / min(_FORCE_TAU_S, t - self._a_start), 1.0)
            self._fx += w * (ax - self._fx)
            self._fy += w * (ay - self._fy)
        self._a_t = t

    # -- the correction -----------------------------------------------------------

    def fresh(self, t: float) -> bool:
        """Both inputs seen within ``stale_s`` of ``t``."""
        stale = self.settings.stale_s
        return t - self._v_t <= stale and t - self._r_t <= stale

    def advance(self, t: float, phi_deg: float) -> None:
        """beta and LP(beta) at time ``t``, a pendulum sample reading ``phi_deg``."""
        s = self.settings
        if not self.fresh(t):
            self._pred, self._force_bad, self._mismatch_since = math.nan, False, math.nan
            self._phi_lp = math.nan
            self._off()
            return
        lp = self._phi_lp
        if lp != lp:
            lp = phi_deg
        else:
            lp += min((t - self._phi_t) / _LEAN_TAU_S, 1.0) * (phi_deg - lp)
        self._phi_lp, self._phi_t = lp, t
        theta_deg = lp + self.beta  # the lean: against the apparent vertical, plus beta (docstring)
        cos_t = math.cos(theta_deg * DEG) if theta_deg == theta_deg else 1.0
        r = (self._r - self.yaw_bias) * DEG / max(cos_t, _MAX_COS_TILT)  # turn rate about the vertical, rad/s
        v = max(self._v + self._slope * (s.speed_lag_s + t - self._v_t), 0.0)  # speed now
        centripetal = v * r
        self._check_force(t, centripetal)
        if t < self._hold_until or self._force_bad:
            self._off()
            return
        if abs(centripetal) > s.max_lateral_accel:
            self._implausible(t, "lateral_accel")
            self._off()
            return
        sin_t = math.sin(theta_deg * DEG) if theta_deg == theta_deg else 0.0
        b = centripetal / G - self._j * r * r * sin_t  # V5: tan(beta)
        beta = math.atan(b)
        stiffness = math.sqrt(1.0 + b * b)
        self.beta, self.beta_rad, self.stiffness = beta * RAD, beta, stiffness
        self.beta_lp = self._lp.step(t, beta, stiffness) * RAD  # V6
        self.active = True

    def _check_force(self, t: float, centripetal: float) -> None:
        """The accelerometer's mean |f| against sqrt(g_ref^2 + (v r)^2), both 2 s means.

        g_ref is |f| learned on the straights (|v r| small, where |f| does not depend on
        v r to first order), so the accelerometer's scale error and local gravity cancel.
        A disagreement lasting 0.5 s turns compensation off (counted once) until an
        agreement has lasted 0.5 s.
        """
        limit = self.settings.max_force_mismatch
        if limit <= 0.0 or t - self._a_t > self.settings.stale_s or t - self._a_start < _FORCE_TAU_S:
            return  # no (settled) accelerometer: no check
        if self._pred != self._pred:
            self._pred, self._pred_t = abs(centripetal), t
            return
        dt = t - self._pred_t
        self._pred += min(dt / _FORCE_TAU_S, 1.0) * (abs(centripetal) - self._pred)
        self._pred_t = t
        fx, fy, g_ref, pred = self._fx, self._fy, self._g_ref, self._pred
        measured = math.sqrt(fx * fx + fy * fy)  # (not math.hypot: its own algorithm, no C twin)
        if pred < _STRAIGHT_ACCEL:
            g_ref = self._g_ref = g_ref + min(dt / _G_REF_TAU_S, 1.0) * (measured - g_ref)
        bad = abs(measured - math.sqrt(g_ref * g_ref + pred * pred)) > limit
        if bad == self._force_bad:
            self._mismatch_since = math.nan
        elif self._mismatch_since != self._mismatch_since:
            self._mismatch_since = t
        elif t - self._mismatch_since >= _FORCE_PERSIST_S:
            self._force_bad = bad
            self._mismatch_since = math.nan
            if bad:
                self.counts["force_mismatch"] += 1

    def _off(self) -> None:
        self.beta = self.beta_lp = self.beta_rad = 0.0
        self.stiffness = 1.0
        self.active = False
        self._lp.started = False  # restart at the current beta when the inputs return

    @property
    def speed(self) -> float:
        """The last speed received, m/s (nan before the first)."""
        return self._v

    @property
    def implausible(self) -> int:
        return sum(self.counts.values())
