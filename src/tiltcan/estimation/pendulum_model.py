"""Gyro-driven pendulum model: the pendulum's own swing predicted from the body rate.

With psi = theta - phi (the pendulum's angle from world-down, CCW positive),
eq. (18) plus the tangential acceleration of a pivot at height l12 above the
tilt axis (``lever`` J = l12 / g), linearised in psi, reads in normalised form

    L psi_dd + K psi_d + psi = K theta_d + J theta_dd

(K = damping, L = inertia, J = lever; J = 0 is eq. 18 as printed). It is a
stable second-order system driven by the body rate, so psi can be *predicted*
from the gyro instead of being *reconstructed* from derivatives of phi as
Algorithms 1-3 do:

    theta = phi + psi_model

Nothing is differentiated: no noise amplification of the encoder's
quantisation, no differentiator delay, and the pendulum's mechanical low-pass
of vibration is kept (Algorithm 2 undoes it by differentiating phi twice).
Controllable canonical form, so the input is never differentiated either:

    x1' = x2,  L x2' = u - x1 - K x2,  psi = K x1 + J x2,   u = theta_d (rad/s)

discretised with the trapezoidal rule (A-stable, no numerical damping) per
actual dt with the input linear between samples. Start and restart after a gyro
gap at the steady state for the current rate (x1 = u, x2 = 0).
"""

from __future__ import annotations

import math

from tiltcan.estimation.algorithms import DEG, RAD
from tiltcan.estimation.settings import PendulumSettings



class PendulumModel:
    __slots__ = ("_k", "_l", "_j", "_x1", "_x2", "_u", "_t", "started")

    def __init__(self, pendulum: PendulumSettings) -> None:
        self.configure(pendulum)
        self.started = False
        self._x1 = self._x2 = self._u = self._t = 0.0

    def configure(self, pendulum: PendulumSettings) -> None:
        self._k, self._l, self._j = pendulum.damping, pendulum.inertia, pendulum.lever

    def step(self, t: float, rate_dps: float, restart: bool) -> None:
        """Advance to time ``t`` with the bias-corrected body rate (deg/s) measured there."""
        u = rate_dps * DEG
        if restart or not self.started:
            self._x1, self._x2 = u, 0.0
            self._u, self._t = u, t
            self.started = True
            return
        h = t - self._t
        k, l = self._k, self._l
        x1, x2 = self._x1, self._x2
        d = l + 0.25 * h * h + 0.5 * h * k
        if d > 0.0:
            x2n = (l * x2 - h * x1 - (0.25 * h * h + 0.5 * h * k) * x2 + 0.5 * h * (self._u + u)) / d
            self._x1 = x1 + 0.5 * h * (x2 + x2n)
            self._x2 = x2n
        self._u, self._t = u, t

    @property
    def psi_deg(self) -> float:
        """Predicted pendulum angle from world-down, theta - phi, deg (nan before the first gyro sample)."""
        if not self.started:
            return math.nan
        return (self._k * self._x1 + self._j * self._x2) * RAD
