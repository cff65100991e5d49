"""A vehicle moving in the plane: speed, path curvature, yaw rate, and the lean they ask for.

Derivation: ``docs/physics.md`` ("On a moving vehicle"). The contact line P1 runs along
a path with speed v(t) and curvature kappa(t) (1/m, positive toward the side a positive
tilt leans to). The heading turns at r = v kappa about the world vertical; P1's
acceleration is v' forward and v r toward the turn's centre: in the roll plane's lateral
axis x (the tilt's CCW-positive convention leans the body toward -x),

    a_P1,x = -v r                                                         (V1)

A point at (r_x, r_y) in body axes from P1 (x_b lateral, y_b up) adds, from the yaw,

    r^2 (r_y sin theta - r_x cos theta)  laterally                         (V2)

(the forward components, v', Coriolis and r', act along the pendulum's hinge and do not
swing it). The body's lean theta(t) is prescribed: the coordinated lean
atan(v r / g) plus an optional rider offset (the rider leans the vehicle more or less
than the coordinated angle). Every profile is a sum of logistic steps with exact
first and second derivatives, so theta, theta_d, theta_dd are exact, as in
:mod:`tiltcan.sim.motions`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tiltcan.errors import SimulationError
from tiltcan.sim.motions import Kinematics, Motion
from tiltcan.sim.rig import STANDARD_GRAVITY

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Profile:
    """start + sum_i delta_i S((t - t_i) / w_i), S the logistic step; value, d/dt, d2/dt2."""

    start: float
    steps: tuple[tuple[float, float, float], ...] = ()  # (t_i, delta_i, width_i)

    def __post_init__(self) -> None:
        for t0, _, w in self.steps:
            if not w > 0:
                raise SimulationError(f"profile step at t = {t0}: width must be > 0 s, got {w!r}")

    def __call__(self, t: Array) -> Kinematics:
        t = np.asarray(t, dtype=float)
        y = np.full_like(t, self.start, dtype=float)
        d1 = np.zeros_like(y)
        d2 = np.zeros_like(y)
        for t0, delta, w in self.steps:
            s = 0.5 * (1.0 + np.tanh(0.5 * (t - t0) / w))
            ds = s * (1.0 - s)
            y += delta * s
            d1 += delta * ds / w
            d2 += delta * ds * (1.0 - 2.0 * s) / (w * w)
        return y, d1, d2


def levels(start: float, changes: tuple[tuple[float, float], ...], width: float) -> Profile:
    """A profile going through ``start`` then each (time, new level), logistic edges of ``width``."""
    steps, last = [], start
    for t0, level in changes:
        steps.append((t0, level - last, width))
        last = level
    return Profile(start, tuple(steps))


@dataclass(frozen=True)
class VehicleMotion(Motion):
    """Body lean of a vehicle on a path: atan(v^2 kappa / g) + offset_per_curvature * kappa.

    ``speed`` (m/s) and ``curvature`` (1/m) are profiles; ``lean_offset_deg`` is the
    rider's extra lean at ``offset_kappa`` (scaled with the curvature, so it is zero on
    the straights): negative = the vehicle leans less than coordinated (rider hanging
    off), positive = more.
    """

    speed: Profile
    curvature: Profile
    lean_offset_deg: float = 0.0
    offset_kappa: float = 1.0 / 30.0
    gravity: float = STANDARD_GRAVITY

    def plane(self, t: Array) -> tuple[Array, Array]:
        """Speed v (m/s) and yaw rate r = v kappa (rad/s, about the world vertical)."""
        v = self.speed(t)[0]
        return v, v * self.curvature(t)[0]

    def kinematics(self, t: Array) -> Kinematics:
        v, v1, v2 = self.speed(t)
        k, k1, k2 = self.curvature(t)
        g = self.gravity
        u = v * v * k / g  # tan of the coordinated lean
        u1 = (2.0 * v * v1 * k + v * v * k1) / g
        u2 = (2.0 * v1 * v1 * k + 2.0 * v * v2 * k + 4.0 * v * v1 * k1 + v * v * k2) / g
        q = 1.0 + u * u
        c = math.radians(self.lean_offset_deg) / self.offset_kappa
        theta = np.arctan(u) + c * k
        theta_d = u1 / q + c * k1
        theta_dd = (u2 * q - 2.0 * u * u1 * u1) / (q * q) + c * k2
        return theta, theta_d, theta_dd


def turn_lateral(motion: Motion, t: Array, theta: Array, lever_x: float, lever_y: float) -> Array:
    """World-lateral acceleration a point at body (lever_x, lever_y) from P1 gets from the path, m/s^2.

    (V1) + (V2); zeros for a motion without a path (a test rig).
    """
    plane = getattr(motion, "plane", None)
    if plane is None:
        return np.zeros_like(np.asarray(t, dtype=float))
    v, r = plane(t)
    return -v * r + r * r * (lever_y * np.sin(theta) - lever_x * np.cos(theta))


def yaw_rate_squared(motion: Motion, t: Array) -> Array:
    """r^2 (rad^2/s^2): the centrifugal term on the pendulum's own mass in the yawing frame."""
    plane = getattr(motion, "plane", None)
    if plane is None:
        return np.zeros_like(np.asarray(t, dtype=float))
    return plane(t)[1] ** 2


def apparent_vertical(motion: Motion, t: Array, theta: Array, l12: float, gravity: float) -> Array:
    """Angle of the specific force at P2 from the world vertical, CCW positive, rad (no vibration).

    atan2(v r - l12 r^2 sin theta, g): the pendulum's steady direction in the turn.
    """
    a_lat = turn_lateral(motion, t, theta, 0.0, l12)
    return np.arctan2(-a_lat, gravity)
