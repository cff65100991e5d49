"""3-D mounting errors of a vehicle installation, in the planar simulator (docs/physics.md, M1-M5).

The simulator is planar: the roll plane, with the forward axis F out of it. A real installation
is not aligned to it. Three errors, each a :class:`~tiltcan.sim.rig.Rig` field:

* ``hinge_yaw_deg`` (beta): the pendulum's hinge is yawed about the body's up axis, so the
  pendulum swings in a plane that contains beta of the forward axis. The forward component w_F
  of the field g_vec - a_P2 then acts on it like a body-lateral field tan(beta) w_F      (M1)
  (exact but for the O(beta^2) factor cos beta on the in-plane terms: 0.06 % at 2 deg);
* ``pitch_deg_per_ms2`` (k_p): the body pitches nose-down p = k_p (-v') under braking (and
  squats under acceleration), so gravity gets a forward component: w_F = -v' + g sin p     (M2)
* ``gyro_tilt_deg`` (gamma): the roll gyro's axis tilted by gamma toward the yaw gyro's axis;
  with the pitch, the roll gyro reads
      theta_d cos gamma + sin gamma (r cos theta) + r sin p                               (M3-M4)
  where r is the turn rate about the world vertical (r cos theta: what the yaw gyro reads).

The accelerometer's and the yaw gyro's own changes under a 2 deg pitch (their axes' scale by
cos p, 0.06 %) are neglected. Everything is zero for a motion without a path (a test rig).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from tiltcan.sim.motions import Motion
from tiltcan.sim.rig import Rig

Array = NDArray[np.float64]


def _plane(motion: Motion, t: Array) -> tuple[Array, Array, Array] | None:
    """(v, v', r) of a vehicle motion; None for a test rig's motion."""
    plane = getattr(motion, "plane", None)
    if plane is None:
        return None
    v, dv, _ = motion.speed(t)  # type: ignore[attr-defined]
    return v, dv, plane(t)[1]


def pitch(rig: Rig, motion: Motion, t: Array) -> Array:
    """Nose-down pitch p = k_p (-v'), rad (M2)."""
    t = np.asarray(t, dtype=float)
    pl = _plane(motion, t) if rig.pitch_deg_per_ms2 else None
    if pl is None:
        return np.zeros_like(t)
    return np.radians(rig.pitch_deg_per_ms2) * -pl[1]


def forward_field(rig: Rig, motion: Motion, t: Array) -> Array:
    """w_F: the forward component of g_vec - a_P2 in body axes, m/s^2 (M2): -v' + g sin p."""
    t = np.asarray(t, dtype=float)
    pl = _plane(motion, t)
    if pl is None:
        return np.zeros_like(t)
    return -pl[1] + rig.gravity * np.sin(pitch(rig, motion, t))


def hinge_acceleration(rig: Rig, motion: Motion, t: Array, theta: Array) -> tuple[Array, Array]:
    """The world-frame pivot acceleration equivalent to a yawed hinge (M1), m/s^2 (x, y).

    A body-lateral field tan(beta) w_F is a pivot acceleration of -tan(beta) w_F L_b, with
    L_b = (cos theta, sin theta) the body's lateral axis in the world.
    """
    t = np.asarray(t, dtype=float)
    if not rig.hinge_yaw_deg:
        return np.zeros_like(t), np.zeros_like(t)
    lat = -math.tan(math.radians(rig.hinge_yaw_deg)) * forward_field(rig, motion, t)
    return lat * np.cos(theta), lat * np.sin(theta)


def roll_gyro_rate(rig: Rig, motion: Motion, t: Array, theta: Array, theta_dot: Array) -> Array:
    """What the roll gyro turns at, rad/s (M3-M4): theta_d cos g + sin g r cos theta + r sin p."""
    t = np.asarray(t, dtype=float)
    if not (rig.gyro_tilt_deg or rig.pitch_deg_per_ms2):
        return theta_dot
    pl = _plane(motion, t)
    if pl is None:
        return theta_dot
    r = pl[2]
    g = math.radians(rig.gyro_tilt_deg)
    return theta_dot * math.cos(g) + math.sin(g) * r * np.cos(theta) + r * np.sin(pitch(rig, motion, t))


def steady_hinge_swing_deg(hinge_yaw_deg: float, decel_ms2: float, pitch_deg: float = 0.0,
                           gravity: float = 9.80665) -> float:
    """The encoder's steady change while braking at ``decel_ms2`` (closed form of M1-M2, upright):
    phi = -atan(tan(beta) (decel + g sin p) / (g cos p)), deg."""
    b, p = math.radians(hinge_yaw_deg), math.radians(pitch_deg)
    return -math.degrees(math.atan(math.tan(b) * (decel_ms2 + gravity * math.sin(p)) / (gravity * math.cos(p))))
