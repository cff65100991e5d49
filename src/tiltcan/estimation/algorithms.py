"""The paper's closed-form tilt estimators, on plain floats (deg, deg/s, deg/s^2).

Sign convention (``docs/estimators.md``): theta = body tilt, CCW positive; phi =
pendulum angle relative to the body, CW positive; psi = theta - phi is the
pendulum's own angle from world-down. Eq. (18) with the pivot at rest,

    C phi_d + I_p (phi_dd - theta_dd) + m g l_p sin(phi - theta) = 0,

solved for theta gives ``theta = phi + asin((C phi_d + I_p (phi_dd - theta_dd)) / (m g l_p))``.
The paper prints eq. (20) and (21) with ``phi - asin``: the opposite sign
(``tests/estimation/test_signs.py`` shows that it fails against simulated physics).

Angles inside asin are rad and rates rad/s; the normalised parameters are
``damping = C / (m g l_p)`` [s] and ``inertia = I_p / (m g l_p)`` [s^2].
"""

from __future__ import annotations

import math

DEG = math.pi / 180.0
RAD = 180.0 / math.pi
_asin = math.asin


def clipped_asin(x: float) -> tuple[float, bool]:
    """asin(x) in rad with x clipped to [-1, 1]; the flag is True when clipping happened."""
    if x > 1.0:
        return 0.5 * math.pi, True
    if x < -1.0:
        return -0.5 * math.pi, True
    if x != x:  # nan propagates, unflagged
        return x, False
    return _asin(x), False


def accel_tilt(ax: float, ay: float) -> float:
    """Eq. (1) with atan2, deg: at rest AccelX = g sin(theta), AccelY = g cos(theta)."""
    return math.atan2(ax, ay) * RAD


def alg1(phi: float, phi_d: float, phi_dd: float, damping: float, inertia: float) -> tuple[float, bool]:
    """Algorithm 1 (eq. 20, corrected sign; theta_dd = 0): theta = phi + asin(K phi_d + L phi_dd)."""
    s, clipped = clipped_asin((damping * phi_d + inertia * phi_dd) * DEG)  # eq. 20
    return phi + s * RAD, clipped


def alg2(
    phi: float, phi_d: float, phi_dd: float, g_d: float, damping: float, inertia: float, lever: float = 0.0
) -> tuple[float, bool]:
    """Algorithm 2 (eq. 21-22, corrected): theta = phi + asin(K phi_d + L phi_dd - (L - J) G_d).

    Eq. 21 writes the body's angular acceleration with the coefficient L = I_p/(m g l_p);
    the full model (docs/physics.md) adds the tangential acceleration of the pivot P2,
    l12 theta_dd, which swings the pendulum the other way: the coefficient is
    (I_p - m l_p l12)/(m g l_p) = L - J with J = l12/g (``lever``). J = 0 is eq. 21
    as printed (with eq. 18's sign).
    """
    s, clipped = clipped_asin((damping * phi_d + inertia * phi_dd - (inertia - lever) * g_d) * DEG)  # eq. 21
    return phi + s * RAD, clipped


def alg3(
    phi: float, phi_d: float, phi_dd: float, g_d: float, g: float, k: float, l: float, m: float, n: float
) -> tuple[float, bool]:
    """Algorithm 3 (eq. 30, our sign): theta = phi + asin(K phi_d + L phi_dd + M G_d) + N G_k.

    K [s], L [s^2], M [s^2] are normalised by m g l_p; N [s] multiplies the rate G_k.
    """
    s, clipped = clipped_asin((k * phi_d + l * phi_dd + m * g_d) * DEG)  # eq. 30
    return phi + s * RAD + n * g, clipped
