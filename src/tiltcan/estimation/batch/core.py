"""The coupled state machine: Kalman filter (eq. 8-11) and gyro-driven pendulum model.

The model is driven by the bias-corrected rate, the bias comes from the Kalman
filter, and the Kalman filter (by default) measures the model: the three are one
recursion. This module runs it over the used gyro samples and the Kalman
measurements only (not the 1 kHz pendulum samples that are not measured), in
feed order, with the same engine objects and arithmetic as ``kalman.TiltKalman``
and ``pendulum_model.PendulumModel``. What it returns is expanded to every event
by ``run.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tiltcan.estimation.algorithms import DEG, RAD
from tiltcan.estimation.kalman import FilterpyEngine, FloatEngine
from tiltcan.estimation.settings import KalmanSettings, PendulumSettings

Array = NDArray[np.float64]
# how a measurement's z is formed in the loop
Z_FIXED, Z_MODEL, Z_ALG3 = 0, 1, 2


@dataclass
class CoreTrace:
    """After each loop step: the Kalman angle and bias (nan before initialisation);
    after each gyro step also the model state (x1, x2, started)."""

    angle: Array
    bias: Array
    x1: Array  # per used gyro sample
    x2: Array


def schedule(meas_t: list[float], update_hz: float) -> list[int]:
    """Role of each valid measurement (finite z, after the first gyro sample in feed order):
    1 initialises the filter, 2 is an update, 0 is skipped by the rate cap.

    Mirrors ``TiltKalman.on_measurement``: the first initialises, then at most
    ``update_hz`` updates per second on the measurements' own timestamps.
    """
    period = 1.0 / update_hz if update_hz > 0.0 else 0.0
    role = [0] * len(meas_t)
    if not meas_t:
        return role
    role[0] = 1
    nxt = meas_t[0] + period
    for i in range(1, len(meas_t)):
        t = meas_t[i]
        if period and t < nxt:
            continue
        nxt = max(nxt + period, t) if period else t
        role[i] = 2
    return role


def run_core(
    steps: list[tuple[int, int]],
    gyro_t: list[float],
    gyro_r: list[float],
    gyro_gap: list[bool],
    meas_t: list[float],
    meas_z: list[float],
    meas_phi: list[float],
    meas_mode: int,
    meas_role: list[int],
    alg3_n: float,
    pendulum: PendulumSettings,
    kalman: KalmanSettings,
) -> CoreTrace:
    """Run the loop. ``steps``: (1, gyro row) or (0, measurement row), in feed order.
    ``meas_role``: 1 initialise, 2 update (from :func:`schedule`); other measurements
    are not in ``steps``. For Z_MODEL ``meas_z`` is unused (``meas_phi`` + psi); for
    Z_ALG3 it holds Algorithm 3 without its ``N * rate`` term."""
    engine: FloatEngine | FilterpyEngine = FilterpyEngine() if kalman.engine == "filterpy" else FloatEngine()
    qg, qb = kalman.gyro_noise**2, kalman.bias_walk**2
    r = kalman.measurement_noise**2
    p11_0 = kalman.initial_bias**2
    kk, ll, jj = pendulum.damping, pendulum.inertia, pendulum.lever
    n = len(steps)
    ang = [math.nan] * n
    bia = [math.nan] * n
    ng = len(gyro_t)
    X1 = [math.nan] * ng
    X2 = [math.nan] * ng
    init = False
    gt = -math.inf
    gv = math.nan
    acc = acc_dt = 0.0
    started = False
    x1 = x2 = mu = mt = 0.0
    theta = b = 0.0  # mirror of the engine's x
    for s, (typ, row) in enumerate(steps):
        if typ == 1:
            t = gyro_t[row]
            rate = gyro_r[row]
            if gyro_gap[row] or gt == -math.inf:  # TiltKalman.on_gyro
                if init:
                    if acc_dt > 0.0:
                        dt = acc_dt
                        engine.predict(dt, acc / dt, qg * dt + qb * dt**3 / 3.0, -qb * dt * dt / 2.0, qb * dt)
                        acc = acc_dt = 0.0
                    engine.inflate(r * 100.0)
                    theta, b = engine.theta, engine.b
                gt, gv = t, rate
                restart = True
            else:
                dt = t - gt
                acc += 0.5 * (gv + rate) * dt
                acc_dt += dt
                gt, gv = t, rate
                restart = gyro_gap[row]
            u = (rate - (b if init else 0.0)) * DEG  # PendulumModel.step
            if restart or not started:
                x1, x2, mu, mt = u, 0.0, u, t
                started = True
            else:
                h = t - mt
                hh = 0.25 * h * h + 0.5 * h * kk
                d = ll + hh
                if d > 0.0:
                    x2n = (ll * x2 - h * x1 - hh * x2 + 0.5 * h * (mu + u)) / d
                    x1 = x1 + 0.5 * h * (x2 + x2n)
                    x2 = x2n
                mu, mt = u, t
            X1[row] = x1
            X2[row] = x2
        else:
            t = meas_t[row]
            if meas_mode == Z_MODEL:
                z = meas_phi[row] + (kk * x1 + jj * x2) * RAD
            elif meas_mode == Z_ALG3:
                z = meas_z[row] + alg3_n * (gv - (b if init else 0.0))
            else:
                z = meas_z[row]
            if meas_role[row] == 1:
                engine.load(z, 0.0, r, 0.0, p11_0)
                acc = acc_dt = 0.0
                init = True
            else:
                if acc_dt > 0.0:
                    dt = acc_dt
                    engine.predict(dt, acc / dt, qg * dt + qb * dt**3 / 3.0, -qb * dt * dt / 2.0, qb * dt)
                    acc = acc_dt = 0.0
                engine.update(z + (gv - engine.b) * (gt - t), r)  # measurement moved to the state's time
            theta, b = engine.theta, engine.b
        if init:
            ang[s] = theta + acc - b * acc_dt
            bia[s] = b
    return CoreTrace(np.array(ang), np.array(bia), np.array(X1), np.array(X2))
