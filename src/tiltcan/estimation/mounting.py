"""Input stage for 3-D mounting errors (docs/physics.md M1-M4): the bank calls it before any estimator.

With the vehicle inputs configured (``estimation.turn.enabled``: VehicleSpeed and YawRate):

* **gyro yaw cross-talk** (a roll gyro tilted by gamma toward the yaw axis reads
  theta_d + c YawRate, c = sin gamma, M3): the gyro is corrected to G - c YawRate before any
  estimator sees it. c starts at ``yaw_crosstalk`` and, with ``identify_crosstalk``, is
  identified online by a two-state Kalman filter x = [c, b] (b: the gyro's bias). With
  I = int G dt and Y = int YawRate dt, I - theta = c Y + b t + const; on 0.5 s block means
  (vibration averages out; exact for a linear model) every 2 s window measures

      z = dI - dtheta_ref = c dY + b dt + v          (H = [dY, dt], R: two block means' noise)

  theta_ref is the pendulum plus the apparent vertical's low-passed tilt (the turn
  compensation's LP(beta)). c is used once its own sigma
  is below ``crosstalk_sigma`` (before: the configured value).
* **hinge yaw** (``hinge_yaw``, beta, from ``tiltcan calibrate --hinge LOG``): braking swings the
  pendulum by -atan(tan(beta) (-v')/g) through its own dynamics (M1); the pendulum reading is
  corrected by that swing low-passed by the pendulum's model (L y'' + K y' + y = u), v' the
  wheel speed's slope over 0.2 s.
"""

from __future__ import annotations

import math
from collections import deque

from tiltcan.estimation.settings import MountingSettings, PendulumSettings

G = 9.80665
_BLOCK_S = 0.5  # reference averaging block
_WINDOW_BLOCKS = 4  # a measurement every 4 blocks (2 s)
_SLOPE_S = 0.2  # speed slope window
_STALE_S = 0.1  # a yaw or speed sample older than this is not used
_R_DEG2 = 0.02  # measurement noise of z (two 0.5 s reference means), deg^2
_Q_BIAS = 4e-4  # bias random walk per window, (deg/s)^2 (0.014 deg/s/sqrt(s))


class MountingCompensation:
    """Corrects the gyro (yaw cross-talk) and the pendulum (hinge yaw) sample by sample."""

    def __init__(self, settings: MountingSettings, pendulum: PendulumSettings) -> None:
        self.configure(settings, pendulum)
        self.x = [settings.yaw_crosstalk, 0.0]  # c, b (deg/s)
        self.P = [[0.05**2, 0.0], [0.0, 4.0]]  # c's prior sigma 0.05 (3 deg of tilt); bias 2 deg/s
        self._yaw = self._yaw_t = math.nan
        self._speeds: deque[tuple[float, float]] = deque()
        self._accel_fwd = 0.0
        self._g_t = math.nan
        self._blocks: list[tuple[float, float, float, float]] = []  # block means: I, Y, theta_ref, t
        self._acc = [0.0, 0.0, 0.0, 0.0, 0]  # block sums of I, Y, theta_ref, t; samples
        self._int = [0.0, 0.0]  # I = int G dt, Y = int YawRate dt since the windows (re)started
        self._block_t = math.nan
        self._ref = math.nan
        self._lp = [0.0, 0.0, math.nan]  # hinge swing LP: y, y', t

    def configure(self, settings: MountingSettings, pendulum: PendulumSettings) -> None:
        self.settings = settings
        self._k, self._l = pendulum.damping, pendulum.inertia
        self._tan_beta = math.tan(math.radians(settings.hinge_yaw))

    @property
    def crosstalk(self) -> float:
        """The c in use (deg/s per deg/s)."""
        s = self.settings
        if s.identify_crosstalk and math.sqrt(self.P[0][0]) < s.crosstalk_sigma:
            return self.x[0]
        return s.yaw_crosstalk

    # -- inputs ---------------------------------------------------------------------------
    def on_yaw(self, t: float, yaw_dps: float) -> None:
        self._yaw, self._yaw_t = yaw_dps, t

    def on_speed(self, t: float, speed_mps: float) -> None:
        q = self._speeds
        q.append((t, speed_mps))
        while q and q[0][0] < t - _SLOPE_S:
            q.popleft()
        if len(q) >= 3:  # least-squares slope
            n = len(q)
            mt = sum(p[0] for p in q) / n
            mv = sum(p[1] for p in q) / n
            den = sum((p[0] - mt) ** 2 for p in q)
            self._accel_fwd = sum((p[0] - mt) * (p[1] - mv) for p in q) / den if den > 0 else 0.0

    def pendulum(self, t: float, phi_deg: float, beta_lp_deg: float) -> float:
        """The pendulum reading less the hinge's braking swing; notes the identification's reference."""
        if self._tan_beta:
            fresh = self._speeds and t - self._speeds[-1][0] <= _STALE_S
            u = -math.degrees(math.atan(self._tan_beta * -self._accel_fwd / G)) if fresh else 0.0
            phi_deg -= self._swing(t, u)
        self._ref = phi_deg + beta_lp_deg
        return phi_deg

    def _swing(self, t: float, u: float) -> float:
        """L y'' + K y' + y = u, semi-implicit Euler per actual dt (the pendulum's own dynamics)."""
        y, yd, t0 = self._lp
        h = t - t0
        if not 0.0 < h < 0.05:
            self._lp = [u if h != h else y, 0.0, t]
            return self._lp[0]
        if self._l <= 0.0:
            self._lp = [u, 0.0, t]
            return u
        ydd = (u - y - self._k * yd) / self._l
        yd += h * ydd
        y += h * yd
        self._lp = [y, yd, t]
        return y

    def gyro(self, t: float, rate_dps: float) -> float:
        """The gyro rate less c YawRate (when a fresh yaw rate is known); feeds the identification."""
        yaw = self._yaw if t - self._yaw_t <= _STALE_S else math.nan
        if self.settings.identify_crosstalk:
            self._observe(t, rate_dps, yaw)
        if yaw != yaw:
            return rate_dps
        return rate_dps - self.crosstalk * yaw

    # -- identification -----------------------------------------------------------------
    def _observe(self, t: float, g: float, yaw: float) -> None:
        """Block means (0.5 s) of I = int G dt, Y = int YawRate dt, theta_ref and t; every 4 blocks
        a window: the model I - theta = c Y + b t + const holds for block means exactly."""
        dt = t - self._g_t
        self._g_t = t
        if not 0.0 < dt < 0.05 or yaw != yaw or self._ref != self._ref:
            self._blocks.clear()  # a gap, no yaw rate or no reference: start the windows again
            self._acc = [0.0, 0.0, 0.0, 0.0, 0]
            self._int = [0.0, 0.0]
            self._block_t = t
            return
        i = self._int
        i[0] += g * dt
        i[1] += yaw * dt
        a = self._acc
        a[0] += i[0]
        a[1] += i[1]
        a[2] += self._ref
        a[3] += t
        a[4] += 1
        if t - self._block_t < _BLOCK_S:
            return
        n = a[4]
        self._blocks.append((a[0] / n, a[1] / n, a[2] / n, a[3] / n))
        self._acc = [0.0, 0.0, 0.0, 0.0, 0]
        self._block_t = t
        if len(self._blocks) > _WINDOW_BLOCKS:
            self._update(self._blocks[0], self._blocks[-1])
            self._blocks = self._blocks[-1:]

    def _update(self, first: tuple[float, float, float, float], last: tuple[float, float, float, float]) -> None:
        """One window's measurement z = dI - dtheta_ref = c dY + b dt (Kalman update of x = [c, b])."""
        z = (last[0] - first[0]) - (last[2] - first[2])
        h0, h1 = last[1] - first[1], last[3] - first[3]  # H
        x, P = self.x, self.P
        P[1][1] += _Q_BIAS  # Q: the bias walks; c is a constant of the mounting
        ph0 = P[0][0] * h0 + P[0][1] * h1
        ph1 = P[1][0] * h0 + P[1][1] * h1
        s = h0 * ph0 + h1 * ph1 + _R_DEG2
        k0, k1 = ph0 / s, ph1 / s  # K = P H' / S
        innov = z - (h0 * x[0] + h1 * x[1])
        x[0] += k0 * innov
        x[1] += k1 * innov
        P[0][0] -= k0 * ph0
        P[0][1] -= k0 * ph1
        P[1][0] -= k1 * ph0
        P[1][1] -= k1 * ph1
