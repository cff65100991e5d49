"""Equation of motion of the pendulum on a tilting, vibrating body, and its integration.

Derivation: ``docs/physics.md``. With psi = theta - phi the pendulum's absolute
angle from world-down (CCW positive) and a = a_P2 the world-frame acceleration of
the pendulum pivot,

    I_p psi_dd = -m l_p [ (g + a_y) sin psi + a_x cos psi ] - C (psi_d - theta_d) - T_f

    a_P2 = a_P1 + l12 [ theta_dd (-cos theta, -sin theta) + theta_d^2 (sin theta, -cos theta) ]

which in the paper's variable phi is

    I_p (phi_dd - theta_dd) + C phi_d + m l_p [ (g + a_y) sin(phi - theta) - a_x cos(theta - phi) ] + T_f = 0

and reduces to eq. (18) when a_P2 = 0. T_f is Coulomb friction opposing the
relative rate (stick when the other torques cannot overcome it).

Because theta(t) and a_P1(t) are prescribed, a_P2(t) is a known function of time:
the only state is (psi, psi_d). Integrated with classical RK4 at a fixed step on
pre-evaluated forcing, plus an impulse-based Coulomb friction step (exact
stick-slip, first order in the friction torque). A tight scalar loop; about
1-2 microseconds per RK4 stage.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tiltcan.errors import SimulationError
from tiltcan.sim.motions import Motion
from tiltcan.sim.mounting import hinge_acceleration
from tiltcan.sim.rig import Rig
from tiltcan.sim.vehicle import turn_lateral, yaw_rate_squared
from tiltcan.sim.vibration import BaseVibration

Array = NDArray[np.float64]

DEFAULT_STEP = 1.0 / 2000.0  # s, the integration (and truth) grid
_CHUNK = 20000  # steps between progress callbacks


def pivot_acceleration(
    rig: Rig, theta: Array, theta_dot: Array, theta_ddot: Array, base_ax: Array, base_ay: Array
) -> tuple[Array, Array]:
    """World-frame acceleration of P2 = P1 + l12 (-sin theta, cos theta), m/s^2."""
    s, c = np.sin(theta), np.cos(theta)
    w2 = theta_dot * theta_dot
    ax = base_ax + rig.l12 * (-theta_ddot * c + w2 * s)
    ay = base_ay + rig.l12 * (-theta_ddot * s - w2 * c)
    return ax, ay


def pendulum_energy(rig: Rig, psi: ArrayLike, psi_dot: ArrayLike) -> Array:
    """Energy of the pendulum about a fixed pivot: 1/2 I_p psi_d^2 + m g l_p (1 - cos psi), J."""
    psi = np.asarray(psi, dtype=float)
    psi_dot = np.asarray(psi_dot, dtype=float)
    return 0.5 * rig.inertia * psi_dot**2 + rig.gravity_torque * (1.0 - np.cos(psi))


@dataclass(frozen=True)
class Trajectory:
    """The integrated motion on a uniform grid ``t = k * step``; angles in rad."""

    step: float
    t: Array
    theta: Array
    theta_dot: Array
    theta_ddot: Array
    psi: Array
    psi_dot: Array
    psi_ddot: Array

    @property
    def phi(self) -> Array:
        """Pendulum angle relative to the body, clockwise positive: theta - psi, rad."""
        return self.theta - self.psi

    def psi_at(self, t: ArrayLike) -> Array:
        """Cubic Hermite interpolation of psi (uses psi_dot; 4th-order accurate)."""
        t = np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1])
        k = np.minimum((t / self.step).astype(np.int64), self.t.size - 2)
        s = t / self.step - k
        h = self.step
        s2, s3 = s * s, s * s * s
        return (
            (2 * s3 - 3 * s2 + 1) * self.psi[k]
            + (s3 - 2 * s2 + s) * h * self.psi_dot[k]
            + (-2 * s3 + 3 * s2) * self.psi[k + 1]
            + (s3 - s2) * h * self.psi_dot[k + 1]
        )


def integrate(
    rig: Rig,
    motion: Motion,
    vibration: BaseVibration,
    seconds: float,
    step: float = DEFAULT_STEP,
    psi0: float = 0.0,
    psi_dot0: float = 0.0,
    progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Integrate the pendulum over [0, seconds] from psi(0) = psi0, psi_d(0) = psi_dot0.

    The default initial state is the pendulum hanging still, world-down.
    """
    if not (math.isfinite(seconds) and seconds > 0):
        raise SimulationError(f"seconds must be > 0, got {seconds!r}")
    if not (math.isfinite(step) and 0 < step <= 0.01):
        raise SimulationError(f"integration step must be in (0, 0.01] s, got {step!r}")
    n = int(math.ceil(seconds / step))
    half = np.arange(2 * n + 1) * (0.5 * step)
    theta, theta_dot, theta_ddot = motion(half)
    bax, bay = vibration.at(half)
    ax, ay = pivot_acceleration(rig, theta, theta_dot, theta_ddot, bax, bay)
    moving = getattr(motion, "plane", None) is not None
    if moving:  # a vehicle on a path: centripetal acceleration of P2 (V1, V2)
        ax = ax + turn_lateral(motion, half, theta, 0.0, rig.l12)
        hx, hy = hinge_acceleration(rig, motion, half, theta)  # a yawed hinge (M1-M2)
        ax, ay = ax + hx, ay + hy
    k_grav = rig.mass * rig.cg_distance / rig.inertia  # 1/m
    gy_l = ((rig.gravity + ay) * k_grav).tolist()
    ax_l = (ax * k_grav).tolist()
    # centrifugal torque on the pendulum's own mass in the yawing frame (V3):
    # m l_p^2 r^2 sin psi cos psi, for a bob whose in-plane inertia about its CG is isotropic
    k_cf = rig.mass * rig.cg_distance**2 / rig.inertia
    cf = (k_cf * yaw_rate_squared(motion, half)) if moving else np.zeros_like(half)
    cf_l = cf.tolist()
    thd_l = theta_dot.tolist()
    th_l = theta.tolist()
    c_i = rig.damping / rig.inertia
    dv_friction = rig.coulomb * step / rig.inertia

    psi = np.empty(n + 1)
    omega = np.empty(n + 1)
    psi[0], omega[0] = psi0, psi_dot0
    p, w = float(psi0), float(psi_dot0)
    h, h2, h6 = step, 0.5 * step, step / 6.0
    sin, cos = math.sin, math.cos
    done = 0
    while done < n:
        stop = min(n, done + _CHUNK)
        for i in range(done, stop):
            j = 2 * i
            g0, x0, r0, q0 = gy_l[j], ax_l[j], thd_l[j], cf_l[j]
            g1, x1, r1, q1 = gy_l[j + 1], ax_l[j + 1], thd_l[j + 1], cf_l[j + 1]
            g2, x2, r2, q2 = gy_l[j + 2], ax_l[j + 2], thd_l[j + 2], cf_l[j + 2]
            sn, cs = sin(p), cos(p)
            a1 = -g0 * sn - x0 * cs + q0 * sn * cs - c_i * (w - r0)
            pp, wp = p + h2 * w, w + h2 * a1
            sn, cs = sin(pp), cos(pp)
            a2 = -g1 * sn - x1 * cs + q1 * sn * cs - c_i * (wp - r1)
            w2 = w + h2 * a2
            pp = p + h2 * wp
            sn, cs = sin(pp), cos(pp)
            a3 = -g1 * sn - x1 * cs + q1 * sn * cs - c_i * (w2 - r1)
            w3 = w + h * a3
            pp = p + h * w2
            sn, cs = sin(pp), cos(pp)
            a4 = -g2 * sn - x2 * cs + q2 * sn * cs - c_i * (w3 - r2)
            p_old = p
            p += h6 * (w + 2.0 * wp + 2.0 * w2 + w3)
            w += h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            if dv_friction:
                rel = w - r2
                if rel > dv_friction:
                    w -= dv_friction
                elif rel < -dv_friction:
                    w += dv_friction
                else:
                    # stick: the friction impulse can stop the relative motion, so the
                    # pendulum turns with the body for this step (phi held); the position
                    # error of this split is below coulomb h^2 / I_p
                    w = r2
                    p = p_old + (th_l[j + 2] - th_l[j])
            psi[i + 1] = p
            omega[i + 1] = w
        done = stop
        if not (math.isfinite(p) and math.isfinite(w)):
            raise SimulationError(f"integration diverged at t = {done * step:.3f} s (check the rig)")
        if progress is not None:
            progress(done / n)

    grid = slice(None, None, 2)
    th, thd, thdd = theta[grid], theta_dot[grid], theta_ddot[grid]
    k = rig.mass * rig.cg_distance / rig.inertia
    psi_ddot = (
        -k * ((rig.gravity + ay[grid]) * np.sin(psi) + ax[grid] * np.cos(psi))
        + cf[grid] * np.sin(psi) * np.cos(psi)
        - c_i * (omega - thd)
    )
    return Trajectory(step, half[grid], th, thd, thdd, psi, omega, psi_ddot)
