"""A small, independent integration of eq. (18) for the estimator tests.

Independent of ``tiltcan.sim`` and of the code under test: the body follows a
prescribed sigmoid tilt, the pivot is at rest (a = 0), and the pendulum obeys

    C phi_d + I_p (phi_dd - theta_dd) + m g l_p sin(phi - theta) = 0      (18)

written for psi = theta - phi (the pendulum's angle from world-down) as
``I_p psi_dd = -m g l_p sin(psi) - C (psi_d - theta_d)``, normalised by m g l_p.
Integrated with scipy's solve_ivp (DOP853, tight tolerances) and sampled at
jittered timestamps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

DAMPING = 0.0302  # s, C / (m g l_p)   (the simulator's default rig)
INERTIA = 0.00604  # s^2, I_p / (m g l_p)


@dataclass
class Log:
    t: np.ndarray  # truth grid
    theta_deg: np.ndarray
    theta_dot_dps: np.ndarray
    pendulum_t: np.ndarray
    pendulum_deg: np.ndarray
    gyro_t: np.ndarray
    gyro_dps: np.ndarray
    accel_t: np.ndarray
    accel_x: np.ndarray
    accel_y: np.ndarray

    def truth_at(self, t: np.ndarray) -> np.ndarray:
        return np.interp(t, self.t, self.theta_deg)


def sigmoid_motion(amplitude_deg: float, centre_s: float, width_s: float):
    """theta(t) = A S((t - c) / w) with S the logistic sigmoid (paper eq. A2); rad, rad/s, rad/s^2."""
    a = np.radians(amplitude_deg)

    def motion(t):
        s = 1.0 / (1.0 + np.exp(-(t - centre_s) / width_s))
        d = s * (1.0 - s) / width_s
        dd = d * (1.0 - 2.0 * s) / width_s
        return a * s, a * d, a * dd

    return motion


def timestamps(rate_hz: float, seconds: float, jitter: float, rng: np.random.Generator, start: float = 0.0) -> np.ndarray:
    n = int(seconds * rate_hz)
    t = start + np.arange(n) / rate_hz + rng.uniform(0.0, jitter / rate_hz, n)
    return t


def simulate_eq18(
    seconds: float = 4.0,
    amplitude_deg: float = 15.0,
    centre_s: float = 1.5,
    width_s: float = 0.15,
    damping: float = DAMPING,
    inertia: float = INERTIA,
    pendulum_hz: float = 500.0,
    gyro_hz: float = 1000.0,
    accel_hz: float = 1000.0,
    jitter: float = 0.3,
    gyro_bias_dps: float = 0.0,
    seed: int = 0,
) -> Log:
    """Noise-free sensors (floats, no quantisation) sampled at jittered times."""
    rng = np.random.default_rng(seed)
    motion = sigmoid_motion(amplitude_deg, centre_s, width_s)

    def rhs(t, y):
        psi, w = y
        _, thd, _ = motion(t)
        return [w, (-np.sin(psi) - damping * (w - thd)) / inertia]

    _, thd0, _ = motion(0.0)
    # start in the steady state of the (tiny) initial rate: psi = asin(K theta_d)
    y0 = [np.arcsin(damping * thd0), 0.0]
    sol = solve_ivp(rhs, (0.0, seconds + 0.01), y0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    grid = np.arange(0.0, seconds, 0.0005)
    th, thd, _ = motion(grid)
    pt = timestamps(pendulum_hz, seconds, jitter, rng)
    gt = timestamps(gyro_hz, seconds, jitter, rng)
    at = timestamps(accel_hz, seconds, jitter, rng)
    th_p, _, _ = motion(pt)
    psi_p = sol.sol(pt)[0]
    _, thd_g, _ = motion(gt)
    th_a, _, _ = motion(at)
    g = 9.80665
    return Log(
        t=grid,
        theta_deg=np.degrees(th),
        theta_dot_dps=np.degrees(thd),
        pendulum_t=pt,
        pendulum_deg=np.degrees(th_p - psi_p),  # phi = theta - psi
        gyro_t=gt,
        gyro_dps=np.degrees(thd_g) + gyro_bias_dps,
        accel_t=at,
        accel_x=g * np.sin(th_a),
        accel_y=g * np.cos(th_a),
    )


def run_bank(bank, log, names=("accel", "pendulum", "alg1", "alg2", "alg3", "kalman", "model"), every: float = 0.002):
    """Replay a log in timestamp order; sample every estimate on a regular output grid.

    Returns (t_out, {name: array}) -- the output times are the times of the reads.
    """
    events = [(t, 0, v, 0.0) for t, v in zip(log.pendulum_t.tolist(), log.pendulum_deg.tolist())]
    events += [(t, 1, v, 0.0) for t, v in zip(log.gyro_t.tolist(), log.gyro_dps.tolist())]
    events += [(t, 2, x, y) for t, x, y in zip(log.accel_t.tolist(), log.accel_x.tolist(), log.accel_y.tolist())]
    events.sort(key=lambda e: e[0])
    out_t: list[float] = []
    out = {n: [] for n in names}
    extra = {"rate": [], "gyro_bias": []}
    due = events[0][0] + every
    for t, kind, a, b in events:
        while due <= t:
            est = bank.estimates()
            out_t.append(due)
            for n in names:
                out[n].append(est.value(n))
            extra["rate"].append(est.rate)
            extra["gyro_bias"].append(est.gyro_bias)
            due += every
        if kind == 0:
            bank.on_pendulum(t, a)
        elif kind == 1:
            bank.on_gyro(t, a)
        else:
            bank.on_accel(t, a, b)
    res = {n: np.asarray(v) for n, v in out.items()}
    res.update({n: np.asarray(v) for n, v in extra.items()})
    return np.asarray(out_t), res
