"""The hot path of ``AdaptiveTilt`` over many samples, in local variables (batch engine only).

:func:`run_fast` does what feeding ``AdaptiveTilt.on_gyro`` / ``on_pendulum`` / ``on_accel``
sample by sample does, with the usual case of each written out in locals instead of
attributes: a gyro sample inside a block of a running filter (the trapezoid of the
filter's gyro integral, Heun's step of :class:`~tiltcan.estimation.adaptive.NonlinearPendulum`,
the still fusion's block sums and turn), a pendulum sample between filter updates (the
still fusion's encoder sums), an accelerometer sample (its sums). Every other sample
(a gap, the filter's start or update, a block's end, stillness ending, the swing going
over the top) is handed to the streaming object itself: the locals are written back, the
object's own method runs, the locals are read again. The usual cases repeat the streaming
methods' float operations in the same order, so the values are bit-identical (tested on
the scenario library, faults and still holds: tests/estimation/test_adaptive_batch.py); a
change to those methods must be made here too, and those tests fail until it is.
"""

from __future__ import annotations

import math

from tiltcan.estimation.adaptive import AdaptiveTilt
from tiltcan.estimation.algorithms import DEG
from tiltcan.estimation.batch.inputs import GYRO, PENDULUM

_sin, _cos = math.sin, math.cos
_NINF = -math.inf
_INF = math.inf
_NAN = math.nan


def applies(est: AdaptiveTilt) -> bool:
    """The configuration the hot path is written for: the nonlinear model and the still fusion on."""
    return est._nonlinear and est._still_on


def _load(est: AdaptiveTilt) -> tuple:
    e, nm, sf = est.engine, est.nmodel, est.still
    return (est._gt, est._gv, est._acc, est._acc_dt, est._phi, est.initialised, est._next, e.b, e.theta,
            nm.psi, nm._p, nm._u, nm._t, nm.started, nm._trig,
            sf._t, sf._bg, sf._bdt, sf._bk, sf._bkk, sf._bn, sf.still, sf._turn, sf.bias, sf._blk_begin,
            sf._bp, sf._ba, sf._ban)


def _store(est: AdaptiveTilt, gt: float, gv: float, acc: float, acc_dt: float, phi: float,
           psi: float, p: float, u: float, nt: float, trig: tuple,
           st: float, bg: float, bdt: float, bk: float, bkk: float, bn: int, turn: float, ban: int) -> None:
    """What the usual cases change (the encoder's and accelerometer's sums are lists, changed in place)."""
    nm, sf = est.nmodel, est.still
    est._gt, est._gv, est._acc, est._acc_dt, est._phi = gt, gv, acc, acc_dt, phi
    nm.psi, nm._p, nm._u, nm._t, nm._trig = psi, p, u, nt, trig
    sf._t, sf._bg, sf._bdt, sf._bk, sf._bkk, sf._bn, sf._turn, sf._ban = st, bg, bdt, bk, bkk, bn, turn, ban


def run_fast(est: AdaptiveTilt, ks: list[int], ts: list[float], xs: list[float], ys: list[float],
             stops: list[int], gap_s: float) -> list[float]:
    """Feed samples ``[0, stops[-1])`` (kind, t, value, AccelY) and return ``est.angle`` after
    each ``stops[i]`` samples; a gyro sample's gap flag by GyroChannel's rule (more than
    ``gap_s`` after the previous gyro sample, or the first). Needs :func:`applies`."""
    k, l, j = est.nmodel._klj
    sf, nm, eng = est.still, est.nmodel, est.engine
    tol, block, use_accel, ox, oy = sf._angle_tol, sf._block, sf._use_accel, sf._ox, sf._oy
    on_g, on_p = est.on_gyro, est.on_pendulum
    (gt, gv, acc, acc_dt, phi, init, nxt, b, theta, psi, p, u_prev, nt, started, trig,
     st, bg, bdt, bk, bkk, bn, still, turn, bias, blk_begin, bp, ba, ban) = _load(est)
    seen, cphi, sphi = trig
    still_angle = sf.angle
    # what changes only where a sample is handed over: whether a gyro sample may take the usual
    # case at all, the bias the model is driven with, and the block's start (inf: no still fusion yet)
    ready = not (gt == _NINF or not started or l <= 0.0 or (init and st == _NINF))
    b0, edge = (b, blk_begin) if init else (0.0, _INF)
    out = []
    i = 0
    for stop in stops:
        for kind, t, x, y in zip(ks[i:stop], ts[i:stop], xs[i:stop], ys[i:stop]):
            if kind == GYRO:
                # AdaptiveTilt.on_gyro's usual case (gt is the previous gyro sample's time: -inf at first)
                y = t - gt > gap_s
                if ready and not y and t - edge < block:
                    dt = t - gt
                    acc1 = acc + 0.5 * (gv + x) * dt  # trapezoid
                    acc_dt1 = acc_dt + dt
                    u = (x - b0) * DEG  # NonlinearPendulum.step, rate - (bias if initialised else 0)
                    if phi is not seen:
                        ph = 0.0 if phi != phi else phi * DEG
                        cphi, sphi, seen = _cos(ph), _sin(ph), phi
                    h = t - nt
                    ju0, ju = j * u_prev, j * u
                    d1 = (p + ju0 * cphi) / l
                    e1 = -_sin(psi) - k * (d1 - u_prev) - ju0 * d1 * sphi
                    p1 = psi + h * d1
                    d2 = (p + h * e1 + ju * cphi) / l
                    e2 = -_sin(p1) - k * (d2 - u) - ju * d2 * sphi
                    psi1 = psi + 0.5 * h * (d1 + d2)
                    if -3.0 < psi1 < 3.0:
                        if init:  # StillFusion.on_gyro within a block
                            kf = theta + acc1 - b * acc_dt1
                            dt2 = t - st
                            turn1 = turn + (x - bias) * dt2 if still else turn
                            if not (still and abs(turn1) > tol):
                                st = t
                                bg += x * dt2
                                bdt += dt2
                                bk += kf
                                bkk += kf * kf
                                bn += 1
                                turn = turn1
                            else:
                                _store(est, gt, gv, acc, acc_dt, phi, psi, p, u_prev, nt, (seen, cphi, sphi),
                                       st, bg, bdt, bk, bkk, bn, turn, ban)
                                on_g(t, x, y)
                                (gt, gv, acc, acc_dt, phi, init, nxt, b, theta, psi, p, u_prev, nt, started, trig,
                                 st, bg, bdt, bk, bkk, bn, still, turn, bias, blk_begin, bp, ba, ban) = _load(est)
                                seen, cphi, sphi = trig
                                still_angle = sf.angle
                                ready = not (gt == _NINF or not started or l <= 0.0 or (init and st == _NINF))
                                b0, edge = (b, blk_begin) if init else (0.0, _INF)
                                continue
                        gt, gv, acc, acc_dt = t, x, acc1, acc_dt1
                        psi, p, u_prev, nt = psi1, p + 0.5 * h * (e1 + e2), u, t
                        continue
                _store(est, gt, gv, acc, acc_dt, phi, psi, p, u_prev, nt, (seen, cphi, sphi),
                       st, bg, bdt, bk, bkk, bn, turn, ban)
                on_g(t, x, y)
            elif kind == PENDULUM:
                # AdaptiveTilt.on_pendulum between filter updates: the still fusion's encoder sums
                if not started or (init and t < nxt):
                    phi = x
                    bp[0] += x
                    bp[1] += x * x
                    bp[2] += 1
                    continue
                # a filter update (or its start): on_pendulum reads the gyro integral, the last gyro
                # sample and the swing, and changes the filter only (and the encoder's sums, in place)
                est._gt, est._gv, est._acc, est._acc_dt, nm.psi = gt, gv, acc, acc_dt, psi
                on_p(t, x)
                phi = x
                acc, acc_dt, init, nxt, b, theta = est._acc, est._acc_dt, est.initialised, est._next, eng.b, eng.theta
                ready = not (gt == _NINF or not started or l <= 0.0 or (init and st == _NINF))
                b0, edge = (b, blk_begin) if init else (0.0, _INF)
                continue
            else:
                if use_accel:  # StillFusion.on_accel
                    ax = x - ox
                    ay = y - oy
                    ba[0] += ax
                    ba[1] += ay
                    ba[2] += ax * ax
                    ba[3] += ay * ay
                    ban += 1
                continue
            (gt, gv, acc, acc_dt, phi, init, nxt, b, theta, psi, p, u_prev, nt, started, trig,
             st, bg, bdt, bk, bkk, bn, still, turn, bias, blk_begin, bp, ba, ban) = _load(est)
            seen, cphi, sphi = trig
            still_angle = sf.angle
            ready = not (gt == _NINF or not started or l <= 0.0 or (init and st == _NINF))
            b0, edge = (b, blk_begin) if init else (0.0, _INF)
        i = stop
        # AdaptiveTilt.angle: the still estimate while still (and estimable), else kf_angle
        if still and still_angle == still_angle:
            out.append(still_angle)
        else:
            out.append(theta + acc - b * acc_dt if init else _NAN)
    _store(est, gt, gv, acc, acc_dt, phi, psi, p, u_prev, nt, (seen, cphi, sphi),
           st, bg, bdt, bk, bkk, bn, turn, ban)
    return out
