# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False, cdivision=True
"""The hot path of ``AdaptiveTilt`` over many samples, compiled (the batch engine only).

Built at install by hatch_build.py (Cython, ``-ffp-contract=off`` so that no multiply-add is
fused: every operation rounds as CPython's float does; ``-fno-builtin-sin -fno-builtin-cos``
so that sin and cos stay the libm calls math.sin/math.cos make, not merged into sincos). Where the kernel is not built, batch/adaptive.py
feeds every sample to the streaming methods; tests/estimation/test_adaptive_batch.py holds the
two bit-identical.

The usual cases (a gyro sample inside a block of a running filter, a pendulum sample between
filter updates or at one, with FloatEngine's predict and update, an accelerometer sample) run
on a C struct of the state; every other sample
is handed to the streaming object: the struct is written back to it (:func:`_store`), the
object's own method runs, the struct is read again (:func:`_load`). The usual cases repeat the
streaming methods' float operations in the same order (the still fusion's sums are
StillFusion.on_gyro/on_pendulum/on_accel's): a change to AdaptiveTilt, NonlinearPendulum or
StillFusion's per-sample methods must be made here too, and those tests fail until it is.
"""

from libc.math cimport sin, cos, fabs, pow, INFINITY, NAN
from libc.stdint cimport int8_t, int64_t

from tiltcan.estimation.algorithms import DEG as _DEG, RAD as _RAD

cdef double DEG = _DEG  # the streaming code's constants, not a second copy of them
cdef double RAD = _RAD

cdef enum:
    PENDULUM = 0
    GYRO = 1


cdef struct State:
    # AdaptiveTilt
    double gt, gv, acc, acc_dt, phi, nxt
    bint init
    # FloatEngine
    double b, theta, P00, P01, P11
    # AdaptiveTilt.on_measurement: the innovation power, the last update's time
    double s, last_update
    # NonlinearPendulum
    double psi, p, u, nt
    bint started
    bint trig_ok  # cphi, sphi belong to phi
    double cphi, sphi
    double beta, fs  # the apparent vertical (turn compensation; 0 and 1 without)
    # StillFusion
    double st, bg, bdt, bk, bkk, turn, bias, blk_begin, still_angle
    long bn, ban, pn
    bint still
    double p0, p1, a0, a1, a2, a3  # the encoder's sums (count pn) and the accelerometer's (count ban)
    # derived where a sample is handed over
    bint ready
    double b0, edge


cdef void _load(object est, State* s, double l) except *:
    e, nm, sf = est.engine, est.nmodel, est.still
    s.gt, s.gv, s.acc, s.acc_dt = est._gt, est._gv, est._acc, est._acc_dt
    phi = est._phi
    s.phi, s.init, s.nxt = phi, est.initialised, est._next
    s.b, s.theta, s.P00, s.P01, s.P11 = e.b, e.theta, e.P00, e.P01, e.P11
    s.s, s.last_update = est._s, est._last_update
    s.psi, s.p, s.u, s.nt, s.started = nm.psi, nm._p, nm._u, nm._t, nm.started
    seen, s.cphi, s.sphi = nm._trig
    s.trig_ok = seen is phi  # NonlinearPendulum.step's test
    s.beta, s.fs = nm.beta, nm.fs
    s.st, s.bg, s.bdt, s.bk, s.bkk, s.bn = sf._t, sf._bg, sf._bdt, sf._bk, sf._bkk, sf._bn
    s.still, s.turn, s.bias, s.blk_begin, s.still_angle = sf.still, sf._turn, sf.bias, sf._blk_begin, sf.angle
    bp, ba = sf._bp, sf._ba
    s.p0, s.p1, s.pn = bp[0], bp[1], bp[2]
    s.a0, s.a1, s.a2, s.a3, s.ban = ba[0], ba[1], ba[2], ba[3], sf._ban
    s.ready = not (s.gt == -INFINITY or not s.started or l <= 0.0 or (s.init and s.st == -INFINITY))
    if s.init:
        s.b0, s.edge = s.b, s.blk_begin
    else:
        s.b0, s.edge = 0.0, INFINITY


cdef void _store(object est, State* s) except *:
    """What the usual cases change (the sums go back into the still fusion's lists, in place)."""
    e, nm, sf = est.engine, est.nmodel, est.still
    e.theta, e.b, e.P00, e.P01, e.P11 = s.theta, s.b, s.P00, s.P01, s.P11
    est._s, est._last_update, est._next = s.s, s.last_update, s.nxt
    cdef object phi = s.phi  # one float object: the trig test sees it as the encoder angle cos/sin belong to
    est._gt, est._gv, est._acc, est._acc_dt, est._phi = s.gt, s.gv, s.acc, s.acc_dt, phi
    nm.psi, nm._p, nm._u, nm._t = s.psi, s.p, s.u, s.nt
    nm._trig = (phi if s.trig_ok else None, s.cphi, s.sphi)
    nm.beta, nm.fs = s.beta, s.fs
    sf.beta = s.beta
    sf._t, sf._bg, sf._bdt, sf._bk, sf._bkk, sf._bn, sf._turn = s.st, s.bg, s.bdt, s.bk, s.bkk, s.bn, s.turn
    bp, ba = sf._bp, sf._ba
    bp[0], bp[1], bp[2] = s.p0, s.p1, s.pn
    ba[0], ba[1], ba[2], ba[3] = s.a0, s.a1, s.a2, s.a3
    sf._ban = s.ban


def run_kernel(object est, const int8_t[::1] ks, const double[::1] ts, const double[::1] xs,
               const double[::1] ys, const double[::1] zs, const double[::1] ws,
               const int64_t[::1] stops, double gap_s, double[::1] out):
    """Feed samples ``[0, stops[-1])`` (kind, t, value, AccelY or, for a pendulum sample, the
    apparent vertical's beta in rad; zs, ws: a pendulum sample's stiffness and LP(beta) in deg,
    AdaptiveTilt.on_pendulum's turn arguments) and set ``out[i]`` to
    ``est.angle`` after ``stops[i]`` samples; a gyro sample's gap flag by GyroChannel's rule
    (more than ``gap_s`` after the previous gyro sample, or the first). Needs
    ``batch.adaptive.applies(est)``."""
    cdef double k, l, j, tol, block, ox, oy
    k, l, j = est.nmodel._klj
    sf = est.still
    tol, block, ox, oy = sf._angle_tol, sf._block, sf._ox, sf._oy
    cdef bint use_accel = sf._use_accel
    cdef double period, tau, gain, rmin, rmax, qg, qb
    period, tau, gain, rmin, rmax, qg, qb = est._period, est._tau, est._gain, est._rmin, est._rmax, est._qg, est._qb
    on_g, on_p = est.on_gyro, est.on_pendulum
    cdef State s
    _load(est, &s, l)
    cdef Py_ssize_t i = 0, n, stop
    cdef int kind
    cdef bint gap
    cdef double t, x, y, dt, acc1, acc_dt1, u, ph, h, ju0, ju, d1, e1, p1, d2, e2, psi1, kf, dt2, turn1, ax, ay, c, sn, rx
    cdef double z, za, w, r, ks0, ks1, p00, p01, p11, sk
    for n in range(stops.shape[0]):
        stop = stops[n]
        while i < stop:
            kind = ks[i]
            t = ts[i]
            x = xs[i]
            i += 1
            if kind == GYRO:
                # AdaptiveTilt.on_gyro's usual case (gt: the previous gyro sample's time, -inf at first)
                gap = t - s.gt > gap_s
                if s.ready and not gap and t - s.edge < block:
                    dt = t - s.gt
                    acc1 = s.acc + 0.5 * (s.gv + x) * dt  # trapezoid
                    acc_dt1 = s.acc_dt + dt
                    u = (x - s.b0) * DEG  # NonlinearPendulum.step, rate - (bias if initialised else 0)
                    if not s.trig_ok:
                        ph = 0.0 if s.phi != s.phi else s.phi * DEG
                        s.cphi, s.sphi, s.trig_ok = cos(ph), sin(ph), True
                    h = t - s.nt
                    ju0, ju = j * s.u, j * u
                    d1 = (s.p + ju0 * s.cphi) / l
                    e1 = -s.fs * sin(s.psi - s.beta) - k * (d1 - s.u) - ju0 * d1 * s.sphi
                    p1 = s.psi + h * d1
                    d2 = (s.p + h * e1 + ju * s.cphi) / l
                    e2 = -s.fs * sin(p1 - s.beta) - k * (d2 - u) - ju * d2 * s.sphi
                    psi1 = s.psi + 0.5 * h * (d1 + d2)
                    if -3.0 < psi1 < 3.0:
                        if s.init:  # StillFusion.on_gyro within a block
                            kf = s.theta + acc1 - s.b * acc_dt1
                            dt2 = t - s.st
                            turn1 = s.turn + (x - s.bias) * dt2 if s.still else s.turn
                            if s.still and fabs(turn1) > tol:
                                _store(est, &s)  # stillness ends: the streaming method
                                on_g(t, x, gap)
                                _load(est, &s, l)
                                continue
                            s.st = t
                            s.bg += x * dt2
                            s.bdt += dt2
                            s.bk += kf
                            s.bkk += kf * kf
                            s.bn += 1
                            s.turn = turn1
                        s.gt, s.gv, s.acc, s.acc_dt = t, x, acc1, acc_dt1
                        s.p = s.p + 0.5 * h * (e1 + e2)
                        s.psi, s.u, s.nt = psi1, u, t
                        continue
                _store(est, &s)
                on_g(t, x, gap)
                _load(est, &s, l)
            elif kind == PENDULUM:
                # AdaptiveTilt.on_pendulum between filter updates: the still fusion's encoder sums
                if not s.started or (s.init and t < s.nxt):
                    s.phi, s.trig_ok = x, False
                    s.beta, s.fs = ys[i - 1], zs[i - 1]
                    s.p0 += x
                    s.p1 += x * x
                    s.pn += 1
                    continue
                if s.init and s.gt != -INFINITY:
                    # AdaptiveTilt.on_pendulum, then on_measurement's update (t >= its next time)
                    s.phi, s.trig_ok = x, False
                    s.beta, s.fs = ys[i - 1], zs[i - 1]
                    s.p0 += x
                    s.p1 += x * x
                    s.pn += 1
                    z = x + s.psi * RAD  # phi + psi_deg
                    if z != z:
                        continue
                    w = s.nxt + period
                    s.nxt = t if t > w else w  # max(next + period, t)
                    dt = s.acc_dt  # _flush: FloatEngine.predict over the integrated gyro (eq. 9, 4)
                    if dt > 0.0:
                        u = s.acc / dt
                        s.theta += dt * (u - s.b)
                        p01, p11 = s.P01, s.P11
                        s.P00 += -2.0 * dt * p01 + dt * dt * p11 + (qg * dt + qb * pow(dt, 3.0) / 3.0)
                        s.P01 = p01 - dt * p11 + -qb * dt * dt / 2.0
                        s.P11 = p11 + qb * dt
                        s.acc = s.acc_dt = 0.0
                    za = z + (s.gv - s.b) * (s.gt - t)  # moved to the state's time
                    y = za - s.theta  # eq. 6
                    w = (t - s.last_update) / tau
                    w = w if w < 1.0 else 1.0  # min(1.0, ...)
                    s.last_update = t
                    s.s += w * (y * y - s.s)  # innovation power
                    r = gain * s.s  # AdaptiveTilt.r: min(max(gain s, r_min), r_max)
                    r = rmin if rmin > r else r
                    r = rmax if rmax < r else r
                    p00, p01, p11 = s.P00, s.P01, s.P11  # FloatEngine.update (eq. 6-8, Joseph form)
                    y = za - s.theta
                    sk = p00 + r
                    ks0, ks1 = p00 / sk, p01 / sk
                    s.theta += ks0 * y
                    s.b += ks1 * y
                    w = 1.0 - ks0
                    s.P00 = w * w * p00 + ks0 * ks0 * r
                    s.P01 = w * (p01 - ks1 * p00) + ks0 * ks1 * r
                    s.P11 = p11 - 2.0 * ks1 * p01 + ks1 * ks1 * (p00 + r)
                    s.b0 = s.b  # the bias the pendulum model's input subtracts (_load's)
                    continue
                _store(est, &s)  # the filter's start
                on_p(t, x, ys[i - 1], zs[i - 1], ws[i - 1])
                _load(est, &s, l)
            elif use_accel:  # StillFusion.on_accel
                y = ys[i - 1]
                ax = x - ox
                ay = y - oy
                if s.beta != 0.0:  # in a turn: rotated by beta (StillFusion.on_accel's operations)
                    c = cos(s.beta)
                    sn = sin(s.beta)
                    rx = ax * c + ay * sn
                    ay = ay * c - ax * sn
                    ax = rx
                s.a0 += ax
                s.a1 += ay
                s.a2 += ax * ax
                s.a3 += ay * ay
                s.ban += 1
        # AdaptiveTilt.angle: the still estimate while still (and estimable), else kf_angle
        if s.still and s.still_angle == s.still_angle:
            out[n] = s.still_angle
        elif s.init:
            out[n] = s.theta + s.acc - s.b * s.acc_dt
        else:
            out[n] = NAN
    _store(est, &s)

