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

Several parameter sets share the block layout (it depends on the data and the
update schedule only): steps 1 and 3 take them on a leading axis, step 2 runs per set.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tiltcan.estimation.algorithms import DEG, RAD
from tiltcan.estimation.kalman import FilterpyEngine, FloatEngine
from tiltcan.estimation.settings import KalmanSettings, PendulumSettings

Array = NDArray[np.float64]
Z_FIXED, Z_MODEL, Z_ALG3 = 0, 1, 2  # how a measurement's z is formed in the loop
BLOCK = 32  # longest block, gyro samples


def schedule(meas_t: list[float], update_hz: float, sorted_times: bool = False) -> NDArray[np.int64]:
    """Role of each valid measurement (finite z, after the first gyro sample in feed order):
    1 initialises the filter, 2 is an update, 0 is skipped by the rate cap.

    Mirrors ``TiltKalman.on_measurement``: the first initialises, then at most
    ``update_hz`` updates per second on the measurements' own timestamps.
    ``sorted_times``: the caller knows ``meas_t`` never decreases; then the skipped ones
    are jumped over by bisection (the same ``t < next`` comparisons decide: the same roles).
    """
    n = len(meas_t)
    period = 1.0 / update_hz if update_hz > 0.0 else 0.0
    role = np.zeros(n, dtype=np.int64)
    if not n:
        return role
    if not period:
        role[:] = 2
        role[0] = 1
        return role
    nxt = meas_t[0] + period
    taken = []
    if sorted_times:  # the next update is the first measurement at or after nxt
        i = bisect_left(meas_t, nxt, 1)
        while i < n:
            nxt = max(nxt + period, meas_t[i])
            taken.append(i)
            i = bisect_left(meas_t, nxt, i + 1)
    else:
        for i in range(1, n):
            t = meas_t[i]
            if t < nxt:
                continue
            nxt = max(nxt + period, t)
            taken.append(i)
    role[taken] = 2
    role[0] = 1
    return role


def regular_schedule(meas_t: Array, update_hz: float) -> NDArray[np.int64] | None:
    """:func:`schedule` for non-decreasing times, as arrays, when no update comes a whole
    period late (None otherwise: then :func:`schedule`). Then each next due time is the last
    plus the period (``max`` never picks the measurement's time), the sequential sums of
    ``np.cumsum`` are the loop's ``nxt + period``, and each update is the first measurement
    at or after its due time (``searchsorted``: the loop's ``t < nxt`` comparisons)."""
    n = meas_t.size
    if n < 2 or not update_hz > 0.0:
        return None
    period = 1.0 / update_hz
    first = float(meas_t[0])
    k = int((float(meas_t[-1]) - first) / period) + 2  # due times: more than there can be updates
    if not 0 < k <= 4 * n:
        return None
    steps = np.full(k, period)
    steps[0] = first + period
    due = np.cumsum(steps)
    at = np.searchsorted(meas_t, due, side="left")
    m = int(np.searchsorted(at, n, side="left"))  # the due times that find a measurement
    if m >= k or (m and at[0] < 1) or not (meas_t[at[:m]] < due[1:m + 1]).all():
        return None
    role = np.zeros(n, dtype=np.int64)
    role[at[:m]] = 2
    role[0] = 1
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


def _propagate(b: Blocks, x1: Array, x2: Array, us: Array, u: Array, k: Array, l: Array,
               keep: bool = False) -> tuple[Array, Array, Array, Array | None, Array | None]:
    """``PendulumModel.step`` across all blocks, position by position.

    ``u[pos, ...]`` is the input and x1, x2, us the start states, all shaped
    ``(..., blocks)``; ``k``, ``l`` (damping, inertia) broadcast against them (a leading
    parameter axis). Returns the end states and, if ``keep``, the states after each
    position (``[pos, ..., blocks]``). Padding positions have h = 0 and repeat the last
    input: a step of zero length, which leaves the state as it is (to the last bit of
    ``l x2 / l``)."""
    h = b.h.reshape(b.h.shape[:1] + (1,) * (x1.ndim - 1) + b.h.shape[1:])  # (pos, 1.., blocks)
    half = 0.5 * h
    hh = 0.25 * h * h + 0.5 * h * k  # as PendulumModel.step writes it
    d = l + hh
    stepping = d > 0.0
    all_step = bool(stepping.all())
    if not all_step:
        d = np.where(stepping, d, 1.0)
    X1 = np.empty(u.shape) if keep else None
    X2 = np.empty(u.shape) if keep else None
    r = b.restart0
    for p in range(u.shape[0]):
        un = u[p]
        x2n = (l * x2 - h[p] * x1 - hh[p] * x2 + half[p] * (us + un)) / d[p]
        x1n = x1 + half[p] * (x2 + x2n)
        if not all_step:
            x1n = np.where(stepping[p], x1n, x1)
            x2n = np.where(stepping[p], x2n, x2)
        if p == 0:  # a restart can only open a block: x1 = u, x2 = 0
            x1n = np.where(r, un, x1n)
            x2n = np.where(r, 0.0, x2n)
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


@dataclass(frozen=True)
class CoreSet:
    """One parameter set for :func:`run_core`: the model's, the filter's, and the measurement
    values (``z``: the fixed ones, or Algorithm 3 without ``N rate`` for Z_ALG3)."""

    pendulum: PendulumSettings
    kalman: KalmanSettings
    alg3_n: float
    z: list[float]


def run_core(
    b: Blocks,
    gyro_t: Array,
    gyro_r: Array,
    meas_t: list[float],
    meas_phi: list[float],
    meas_mode: int,
    meas_role: list[int],
    sets: list[CoreSet],
) -> list[CoreTrace]:
    """Run the coupled recursion for every parameter set (the numpy passes take them all
    at once on a leading axis); the measurements are the taken ones, in feed order."""
    nb = b.start.size
    n = gyro_t.size
    P = len(sets)
    k = np.array([c.pendulum.damping for c in sets])
    l = np.array([c.pendulum.inertia for c in sets])
    traces = [CoreTrace(np.full(n, np.nan), np.full(n, np.nan), np.full(len(meas_t), np.nan),
                        np.full(len(meas_t), np.nan), np.full(n, np.nan), np.full(n, np.nan)) for _ in sets]
    if nb == 0:  # no gyro: no Kalman filter, no model
        return traces
    # 1. the blocks' affine maps: runs e1, e2, e3 (Phi's columns), rate (rho), unit bias (Gamma)
    width = b.rows.shape[0]
    u = np.zeros((width, P, 5, nb))
    u[:, :, 3] = (gyro_r[b.rows] * DEG)[:, None, :]
    u[:, :, 4] = DEG
    x1s, x2s, uss = (np.zeros((P, 5, nb)) for _ in range(3))
    x1s[:, 0], x2s[:, 1], uss[:, 2] = 1.0, 1.0, 1.0
    kb, lb = k[:, None, None], l[:, None, None]
    e1, e2, _, _, _ = _propagate(b, x1s, x2s, uss, u, kb, lb)
    starts = np.empty((4, P, nb))
    for i, (tr, c) in enumerate(zip(traces, sets)):
        maps = (e1[i], e2[i], u[-1, i])  # x1, x2, u_prev at the end, per run; u_prev is the last input
        starts[:, i] = _loop(b, gyro_t, gyro_r, meas_t, meas_phi, meas_mode, meas_role, c, maps, tr)
    return _fill(b, gyro_r, starts, k, l, traces)


def _loop(b: Blocks, gyro_t: Array, gyro_r: Array, meas_t: list[float], meas_phi: list[float], meas_mode: int,
          meas_role: list[int], c: CoreSet, maps: tuple[Array, Array, Array], tr: CoreTrace) -> Array:
    """2. The float loop over blocks and taken measurements for one parameter set. Fills
    ``tr``'s measurement values and Kalman state per block; returns (x1, x2, u_prev, bias)
    at each block's start."""
    kalman = c.kalman
    kk, jj = c.pendulum.damping, c.pendulum.lever
    nb = b.start.size
    engine: FloatEngine | FilterpyEngine = FilterpyEngine() if kalman.engine == "filterpy" else FloatEngine()
    qg, qb = kalman.gyro_noise**2, kalman.bias_walk**2
    rr = kalman.measurement_noise**2
    p11_0 = kalman.initial_bias**2
    ang_m, bia_m = tr.angle_m, tr.bias_m
    nm = len(meas_t)
    a_m, b_m = [math.nan] * nm, [math.nan] * nm
    th0, bi0, ac0, ad0 = [math.nan] * nb, [math.nan] * nb, [0.0] * nb, [0.0] * nb
    z1s, z2s, z3s, beta = [0.0] * nb, [0.0] * nb, [0.0] * nb, [0.0] * nb
    x1e, x2e, ue = maps
    m11, m12, m13, r1, g1 = (x1e[j].tolist() for j in range(5))  # run j: column j of Phi, rho, Gamma
    m21, m22, m23, r2, g2 = (x2e[j].tolist() for j in range(5))
    m31, m32, m33, r3, g3 = (ue[j].tolist() for j in range(5))
    t_end, r_end = gyro_t[b.end].tolist(), gyro_r[b.end].tolist()
    meas_z = c.z
    n3 = c.alg3_n
    init = False
    acc = acc_dt = 0.0
    z1 = z2 = z3 = 0.0
    mf = b.meas_from
    gap, bacc, bdt = b.gap, b.acc, b.acc_dt
    gv = gt = math.nan
    for i in range(nb):
        if gap[i] and init:  # TiltKalman.on_gyro: a restart flushes and inflates
            if acc_dt > 0.0:
                dt = acc_dt
                engine.predict(dt, acc / dt, qg * dt + qb * dt**3 / 3.0, -qb * dt * dt / 2.0, qb * dt)  # eq. 9, 4
                acc = acc_dt = 0.0
            engine.inflate(rr * 100.0)
        bias = engine.b if init else 0.0
        if init:
            th0[i], bi0[i] = engine.theta, engine.b
        ac0[i], ad0[i] = acc, acc_dt
        z1s[i], z2s[i], z3s[i], beta[i] = z1, z2, z3, bias
        z1, z2, z3 = (m11[i] * z1 + m12[i] * z2 + m13[i] * z3 + r1[i] - bias * g1[i],
                      m21[i] * z1 + m22[i] * z2 + m23[i] * z3 + r2[i] - bias * g2[i],
                      m31[i] * z1 + m32[i] * z2 + m33[i] * z3 + r3[i] - bias * g3[i])
        acc += bacc[i]
        acc_dt += bdt[i]
        gt, gv = t_end[i], r_end[i]
        for m in range(mf[i], mf[i + 1]):
            if meas_mode == Z_MODEL:
                z = meas_phi[m] + (kk * z1 + jj * z2) * RAD
            elif meas_mode == Z_ALG3:
                z = meas_z[m] + n3 * (gv - (engine.b if init else 0.0))
            else:
                z = meas_z[m]
            if meas_role[m] == 1:
                engine.load(z, 0.0, rr, 0.0, p11_0)
                init = True
            else:
                if acc_dt > 0.0:
                    dt = acc_dt
                    engine.predict(dt, acc / dt, qg * dt + qb * dt**3 / 3.0, -qb * dt * dt / 2.0, qb * dt)
                engine.update(z + (gv - engine.b) * (gt - meas_t[m]), rr)  # eq. 6-8; z moved to the state's time
            acc = acc_dt = 0.0
            a_m[m], b_m[m] = engine.theta, engine.b
    ang_m[:] = a_m
    bia_m[:] = b_m
    if nb:
        length = b.end - b.start + 1
        th, bi = np.repeat(th0, length), np.repeat(bi0, length)
        acc_g = np.repeat(ac0, length) + b.cum
        dt_g = np.repeat(ad0, length) + b.cum_dt
        tr.angle_g[:] = th + acc_g - bi * dt_g  # TiltKalman.angle
        tr.bias_g[:] = bi
    return np.array([z1s, z2s, z3s, beta])


def _fill(b: Blocks, gyro_r: Array, starts: Array, k: Array, l: Array, traces: list[CoreTrace]) -> list[CoreTrace]:
    """3. The model at every gyro sample of every set, from the blocks' start states."""
    z1s, z2s, z3s, beta = starts
    ub = (gyro_r[b.rows][:, None, :] - beta[None]) * DEG  # (pos, set, block)
    _, _, _, X1, X2 = _propagate(b, z1s, z2s, z3s, ub, k[:, None], l[:, None], keep=True)
    rows = b.rows[b.valid]
    for i, tr in enumerate(traces):
        tr.x1[rows] = X1[:, i][b.valid]
        tr.x2[rows] = X2[:, i][b.valid]
    return traces
