"""The coupled state machine: Kalman filter (eq. 8-11) and gyro-driven pendulum model.

The model is driven by the bias-corrected rate, the bias comes from the Kalman
filter, and the Kalman filter (by default) measures the model: one recursion. But
the bias changes only at Kalman updates (50 Hz), so the gyro samples fall into
*blocks* -- runs between two Kalman events (a measurement taken, a gyro restart;
at most ``BLOCK`` samples) -- in which the model is a linear time-varying system
with a known input:

1. For every block at once (numpy, one pass per position in the block), the
   block's affine map of the model state z = (x1, x2, u_prev):
   ``z_end = Phi z_start + rho - beta Gamma`` (Phi from unit start states, rho the
   response to the gyro rate, Gamma to a unit bias), and the block's trapezoid
   integral of the gyro (the Kalman predict's input).
2. A float loop over blocks and Kalman events only (~50 + 1000/BLOCK per second of
   log): the model state at block ends, the Kalman predict/update with the same
   engine objects as ``kalman.TiltKalman``.
3. For every block at once again, the model at each gyro sample from its block's
   start state, with the streaming step's arithmetic (``PendulumModel.step``).

A leading parameter axis is not needed here: the caller loops over parameter sets
and shares the block layout (it depends on the data and the update schedule only).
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
Z_FIXED, Z_MODEL, Z_ALG3 = 0, 1, 2  # how a measurement's z is formed in the loop
BLOCK = 32  # longest block, gyro samples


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
    if not period:
        return [1] + [2] * (len(meas_t) - 1)
    nxt = meas_t[0] + period
    for i in range(1, len(meas_t)):
        t = meas_t[i]
        if t < nxt:
            continue
        nxt = max(nxt + period, t)
        role[i] = 2
    return role


@dataclass(frozen=True)
class Blocks:
    """The gyro samples cut at Kalman events; depends on the data and schedule only."""

    start: NDArray[np.int64]  # first gyro row of each block
    end: NDArray[np.int64]  # last
    gap: list[bool]  # the block starts with a gyro restart
    rows: NDArray[np.int64]  # (width, blocks): gyro rows, padded with the block's last row
    valid: NDArray[np.bool_]  # (width, blocks)
    h: Array  # (width, blocks): time since the previous gyro sample (0 where padded)
    restart0: NDArray[np.bool_]  # (blocks,): the block opens with a restart
    acc: list[float]  # trapezoid integral of the gyro over the block (deg)
    acc_dt: list[float]
    cum: Array  # per gyro row: running trapezoid integral within its block, after the row
    cum_dt: Array
    meas_from: list[int]  # measurements meas_from[b] .. meas_from[b + 1] - 1 follow block b


def blocks(gyro_t: Array, gyro_r: Array, gyro_restart: NDArray[np.bool_], meas_gyro: NDArray[np.int64]) -> Blocks:
    """Cut the gyro rows after every taken measurement's gyro row and at restarts."""
    n = gyro_t.size
    cut = gyro_restart.copy()
    after = meas_gyro + 1
    cut[after[after < n]] = True
    if n:
        cut[0] = True
    starts = np.flatnonzero(cut)
    seg = np.repeat(starts, np.diff(np.append(starts, n)))
    pos = np.arange(n) - seg
    cut |= pos % BLOCK == 0
    start = np.flatnonzero(cut)
    end = np.append(start[1:] - 1, n - 1).astype(np.int64) if n else start.copy()
    length = end - start + 1
    width = int(length.max()) if n else 1
    rows = start[None, :] + np.arange(width)[:, None]
    valid = rows <= end[None, :]
    rows = np.minimum(rows, end[None, :])
    dt = np.ones(n)
    if n > 1:
        dt[1:] = gyro_t[1:] - gyro_t[:-1]
    term = np.zeros(n)
    dterm = np.zeros(n)
    if n > 1:
        term[1:] = 0.5 * (gyro_r[:-1] + gyro_r[1:]) * dt[1:]  # trapezoid between gyro samples
        dterm[1:] = dt[1:]
    term[gyro_restart] = 0.0
    dterm[gyro_restart] = 0.0
    cum = np.zeros(n)
    cum_dt = np.zeros(n)
    acc = dacc = np.zeros(0)
    if n:
        acc = np.add.reduceat(term, start)
        dacc = np.add.reduceat(dterm, start)
        bstart = np.repeat(start, length)
        c = np.cumsum(term)
        cd = np.cumsum(dterm)
        c0 = np.where(bstart > 0, c[np.maximum(bstart - 1, 0)], 0.0)
        cd0 = np.where(bstart > 0, cd[np.maximum(bstart - 1, 0)], 0.0)
        cum, cum_dt = c - c0, cd - cd0
    meas_block = np.searchsorted(start, meas_gyro, side="right") - 1
    meas_from = np.searchsorted(meas_block, np.arange(start.size + 1), side="left")
    h = np.where(valid, dt[rows], 0.0)
    return Blocks(start, end, gyro_restart[start].tolist(), rows, valid, h, gyro_restart[start],
                  acc.tolist(), dacc.tolist(), cum, cum_dt, meas_from.tolist())


def _propagate(b: Blocks, x1: Array, x2: Array, us: Array, u: Array, k: float, l: float,
               keep: bool = False) -> tuple[Array, Array, Array, Array | None, Array | None]:
    """``PendulumModel.step`` across all blocks, position by position. ``u[pos, ..., block]``
    is the input; x1, x2, us are ``[..., block]`` start states. Returns the end states
    and, if ``keep``, the states after each position (``[pos, ..., block]``).

    Padding positions have h = 0 and repeat the last input: a step of zero length,
    which leaves the state as it is (to the last bit of ``l x2 / l``)."""
    h = b.h  # (pos, block)
    half = 0.5 * h
    hh = 0.25 * h * h + 0.5 * h * k  # as PendulumModel.step writes it
    d = l + hh
    stepping = d > 0.0
    if not stepping.all():
        d = np.where(stepping, d, 1.0)
    X1 = np.empty(u.shape) if keep else None
    X2 = np.empty(u.shape) if keep else None
    width = u.shape[0]
    for p in range(width):
        un = u[p]
        x2n = (l * x2 - h[p] * x1 - hh[p] * x2 + half[p] * (us + un)) / d[p]
        x1n = x1 + half[p] * (x2 + x2n)
        if p == 0:  # a restart can only open a block
            r = b.restart0
            x1n = np.where(r, un, x1n)
            x2n = np.where(r, 0.0, x2n)
        if not stepping[p].all():
            x1n = np.where(stepping[p] | (b.restart0 if p == 0 else False), x1n, x1)
            x2n = np.where(stepping[p] | (b.restart0 if p == 0 else False), x2n, x2)
        x1, x2, us = x1n, x2n, un
        if keep:
            X1[p] = x1
            X2[p] = x2
    return x1, x2, us, X1, X2


@dataclass
class CoreTrace:
    angle_g: Array  # Kalman angle after each gyro row (nan before initialisation)
    bias_g: Array
    angle_m: Array  # after each taken measurement
    bias_m: Array
    x1: Array  # model state after each gyro row
    x2: Array


def run_core(
    b: Blocks,
    gyro_t: Array,
    gyro_r: Array,
    meas_t: list[float],
    meas_z: list[float],
    meas_phi: list[float],
    meas_mode: int,
    meas_role: list[int],
    alg3_n: float,
    pendulum: PendulumSettings,
    kalman: KalmanSettings,
) -> CoreTrace:
    """Run the coupled recursion over the blocks; the measurements are the taken ones, in order."""
    kk, ll, jj = pendulum.damping, pendulum.inertia, pendulum.lever
    nb = b.start.size
    n = gyro_t.size
    # 1. the blocks' affine maps: runs e1, e2, e3 (Phi's columns), rate (rho), unit bias (Gamma)
    u_rate = gyro_r[b.rows] * DEG
    u = np.zeros((b.rows.shape[0], 5, nb))
    if nb:
        u[:, 3] = u_rate
        u[:, 4] = DEG
    eye = np.zeros((5, nb))
    x1s, x2s, uss = eye.copy(), eye.copy(), eye.copy()
    x1s[0], x2s[1], uss[2] = 1.0, 1.0, 1.0
    e1, e2, e3, _, _ = _propagate(b, x1s, x2s, uss, u, kk, ll)
    m11, m21, m31 = e1[0].tolist(), e2[0].tolist(), e3[0].tolist()  # first index: run
    m12, m22, m32 = e1[1].tolist(), e2[1].tolist(), e3[1].tolist()
    m13, m23, m33 = e1[2].tolist(), e2[2].tolist(), e3[2].tolist()
    r1, r2, r3 = e1[3].tolist(), e2[3].tolist(), e3[3].tolist()
    g1, g2, g3 = e1[4].tolist(), e2[4].tolist(), e3[4].tolist()
    # 2. the float loop over blocks and measurements
    engine: FloatEngine | FilterpyEngine = FilterpyEngine() if kalman.engine == "filterpy" else FloatEngine()
    qg, qb = kalman.gyro_noise**2, kalman.bias_walk**2
    rr = kalman.measurement_noise**2
    p11_0 = kalman.initial_bias**2
    nm = len(meas_t)
    ang_m, bia_m = [math.nan] * nm, [math.nan] * nm
    th0, bi0, ac0, ad0 = [math.nan] * nb, [math.nan] * nb, [0.0] * nb, [0.0] * nb
    z1s, z2s, z3s, beta = [0.0] * nb, [0.0] * nb, [0.0] * nb, [0.0] * nb
    t_end, r_end = gyro_t[b.end].tolist(), gyro_r[b.end].tolist()
    init = False
    acc = acc_dt = 0.0
    z1 = z2 = z3 = 0.0
    mf = b.meas_from
    for i in range(nb):
        if b.gap[i] and init and acc_dt > 0.0:  # TiltKalman.on_gyro: a restart flushes and inflates
            dt = acc_dt
            engine.predict(dt, acc / dt, qg * dt + qb * dt**3 / 3.0, -qb * dt * dt / 2.0, qb * dt)
            acc = acc_dt = 0.0
        if b.gap[i] and init:
            engine.inflate(rr * 100.0)
        bias = engine.b if init else 0.0
        if init:
            th0[i], bi0[i] = engine.theta, engine.b
        ac0[i], ad0[i] = acc, acc_dt
        z1s[i], z2s[i], z3s[i], beta[i] = z1, z2, z3, bias
        z1, z2, z3 = (m11[i] * z1 + m12[i] * z2 + m13[i] * z3 + r1[i] - bias * g1[i],
                      m21[i] * z1 + m22[i] * z2 + m23[i] * z3 + r2[i] - bias * g2[i],
                      m31[i] * z1 + m32[i] * z2 + m33[i] * z3 + r3[i] - bias * g3[i])
        acc += b.acc[i]
        acc_dt += b.acc_dt[i]
        gt, gv = t_end[i], r_end[i]
        for m in range(mf[i], mf[i + 1]):
            if meas_mode == Z_MODEL:
                z = meas_phi[m] + (kk * z1 + jj * z2) * RAD
            elif meas_mode == Z_ALG3:
                z = meas_z[m] + alg3_n * (gv - (engine.b if init else 0.0))
            else:
                z = meas_z[m]
            if meas_role[m] == 1:
                engine.load(z, 0.0, rr, 0.0, p11_0)
                init = True
            else:
                if acc_dt > 0.0:
                    dt = acc_dt
                    engine.predict(dt, acc / dt, qg * dt + qb * dt**3 / 3.0, -qb * dt * dt / 2.0, qb * dt)
                engine.update(z + (gv - engine.b) * (gt - meas_t[m]), rr)  # measurement moved to the state's time
            acc = acc_dt = 0.0
            ang_m[m], bia_m[m] = engine.theta, engine.b
    # 3. the model at every gyro sample, from each block's start state and bias
    x1 = np.full(n, np.nan)
    x2 = np.full(n, np.nan)
    angle_g = np.full(n, np.nan)
    bias_g = np.full(n, np.nan)
    if nb:
        ub = (gyro_r[b.rows] - np.asarray(beta)[None, :]) * DEG
        _, _, _, X1, X2 = _propagate(b, np.asarray(z1s), np.asarray(z2s), np.asarray(z3s), ub, kk, ll, keep=True)
        x1[b.rows[b.valid]] = X1[b.valid]
        x2[b.rows[b.valid]] = X2[b.valid]
        length = b.end - b.start + 1
        th, bi = np.repeat(th0, length), np.repeat(bi0, length)
        acc_g = np.repeat(ac0, length) + b.cum
        dt_g = np.repeat(ad0, length) + b.cum_dt
        angle_g = th + acc_g - bi * dt_g  # TiltKalman.angle
        bias_g = bi
    return CoreTrace(angle_g, bias_g, np.asarray(ang_m), np.asarray(bia_m), x1, x2)
