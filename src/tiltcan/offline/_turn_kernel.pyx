# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False, cdivision=True
"""The batch turn pass's hot path (tiltcan.offline.turn), compiled like the adaptive kernel
(hatch_build.py: no fused multiply-add, sin/cos/atan the libm calls math makes).

Pendulum and accelerometer samples run on a C struct of :class:`TurnCompensation`'s state,
repeating ``advance`` (with ``_check_force`` and ``_SecondOrderLP.step``) and ``on_accel``'s
float operations in the same order, and ``on_speed`` and ``on_yaw`` (their slope window and
standstill sums included); a speed or yaw sample that counts as implausible and every pendulum
sample that would go to the object's own methods, the
struct written back first (:func:`_store`) and read again after. A change to those methods
must be made here too: tests/logs/test_batch_turn.py holds the batch pass and the stream
byte-identical.
"""

from libc.math cimport sin, cos, atan, sqrt, fabs, INFINITY, NAN
from libc.stdint cimport int8_t, uint8_t

from tiltcan.estimation import turn as _turn
from tiltcan.estimation.algorithms import DEG as _DEG, RAD as _RAD

cdef double DEG = _DEG
cdef double RAD = _RAD
cdef double G = _turn.G
cdef double MAX_COS = _turn._MAX_COS_TILT
cdef double FORCE_TAU = _turn._FORCE_TAU_S
cdef double FORCE_PERSIST = _turn._FORCE_PERSIST_S
cdef double STRAIGHT = _turn._STRAIGHT_ACCEL
cdef double G_REF_TAU = _turn._G_REF_TAU_S
cdef double LEAN_TAU = _turn._LEAN_TAU_S
cdef double SLOPE_WINDOW = _turn._SLOPE_WINDOW_S
cdef double STANDSTILL = _turn._STANDSTILL_S
DEF QN = 64  # speed samples the slope window can hold here (more: the object's own method)

cdef enum:
    P = 0
    A = 1
    V = 2


cdef struct S:
    # on_speed / on_yaw's state (their usual cases run here; _implausible's hold is read only)
    double v_t, r_t, v, r, slope, hold_until, yaw_bias, still_since, yaw_sum
    long yaw_n
    double qt[QN]  # the slope window (TurnCompensation._speeds), oldest first
    double qv[QN]
    int qn
    bint q_over
    # written here
    double fx, fy, a_t, a_start, pred, pred_t, g_ref, mismatch_since
    bint force_bad, active
    double beta, beta_lp, beta_rad, stiffness, phi_lp, phi_t
    double ly, lz, lu, lt
    bint lstarted
    # settings
    double stale, lag, max_lat, limit, j, k, l, yaw_fs, max_rate


cdef void _load_inputs(object c, S* s) except *:
    s.v_t, s.r_t, s.v, s.r, s.slope = c._v_t, c._r_t, c._v, c._r, c._slope
    s.hold_until, s.yaw_bias, s.still_since = c._hold_until, c.yaw_bias, c._still_since
    s.yaw_sum, s.yaw_n = c._yaw_sum, c._yaw_n
    speeds = c._speeds
    s.qn = 0
    s.q_over = len(speeds) > QN  # never at 50-100 Hz over 0.2 s: then the object keeps the window
    if not s.q_over:
        for tq, vq in speeds:
            s.qt[s.qn], s.qv[s.qn] = tq, vq
            s.qn += 1


cdef void _store_inputs(object c, S* s) except *:
    c._v_t, c._r_t, c._v, c._r, c._slope = s.v_t, s.r_t, s.v, s.r, s.slope
    c.yaw_bias, c._still_since, c._yaw_sum, c._yaw_n = s.yaw_bias, s.still_since, s.yaw_sum, s.yaw_n
    if not s.q_over:
        speeds = c._speeds
        speeds.clear()
        speeds.extend([(s.qt[i], s.qv[i]) for i in range(s.qn)])


cdef void _load(object c, S* s) except *:
    _load_inputs(c, s)
    s.fx, s.fy, s.a_t, s.a_start, s.pred, s.pred_t = c._fx, c._fy, c._a_t, c._a_start, c._pred, c._pred_t
    s.g_ref, s.mismatch_since, s.force_bad, s.active = c._g_ref, c._mismatch_since, c._force_bad, c.active
    s.beta, s.beta_lp, s.beta_rad, s.stiffness = c.beta, c.beta_lp, c.beta_rad, c.stiffness
    s.phi_lp, s.phi_t = c._phi_lp, c._phi_t
    lp = c._lp
    s.ly, s.lz, s.lu, s.lt, s.lstarted, s.k, s.l = lp.y, lp.z, lp.u, lp.t, lp.started, lp.k, lp.l
    st = c.settings
    s.stale, s.lag, s.max_lat, s.limit, s.j = st.stale_s, st.speed_lag_s, st.max_lateral_accel, st.max_force_mismatch, c._j
    s.yaw_fs, s.max_rate = st.yaw_full_scale, st.max_speed_rate


cdef void _store(object c, S* s) except *:
    _store_inputs(c, s)
    c._fx, c._fy, c._a_t, c._a_start, c._pred, c._pred_t = s.fx, s.fy, s.a_t, s.a_start, s.pred, s.pred_t
    c._g_ref, c._mismatch_since, c._force_bad, c.active = s.g_ref, s.mismatch_since, s.force_bad, s.active
    c.beta, c.beta_lp, c.beta_rad, c.stiffness = s.beta, s.beta_lp, s.beta_rad, s.stiffness
    c._phi_lp, c._phi_t = s.phi_lp, s.phi_t
    lp = c._lp
    lp.y, lp.z, lp.u, lp.t, lp.started = s.ly, s.lz, s.lu, s.lt, s.lstarted


cdef inline void _off(S* s):
    s.beta = s.beta_lp = s.beta_rad = 0.0
    s.stiffness = 1.0
    s.active = False
    s.lstarted = False


cdef inline double _min1(double x):
    return 1.0 if 1.0 < x else x  # Python's min(x, 1.0)


cdef bint _advance(S* s, double t, double phi):
    """TurnCompensation.advance; False (nothing changed) where the object must run it."""
    cdef double lp, w, theta, cos_t, den, r, x, v, c, sin_t, b, beta, fs, h, a, d, zn
    cdef double pred, pred_t, g_ref, since, dt, measured
    cdef bint bad, force_bad
    if not (t - s.v_t <= s.stale and t - s.r_t <= s.stale):
        s.pred, s.force_bad, s.mismatch_since = NAN, False, NAN
        s.phi_lp = NAN
        _off(s)
        return True
    lp = s.phi_lp
    if lp != lp:
        lp = phi
    else:
        lp += _min1((t - s.phi_t) / LEAN_TAU) * (phi - lp)
    theta = lp + s.beta
    cos_t = cos(theta * DEG) if theta == theta else 1.0
    den = MAX_COS if MAX_COS > cos_t else cos_t
    r = (s.r - s.yaw_bias) * DEG / den
    x = s.v + s.slope * (s.lag + t - s.v_t)
    v = 0.0 if 0.0 > x else x
    c = v * r
    # _check_force, on locals (committed below)
    pred, pred_t, g_ref, since, force_bad = s.pred, s.pred_t, s.g_ref, s.mismatch_since, s.force_bad
    if not (s.limit <= 0.0 or t - s.a_t > s.stale or t - s.a_start < FORCE_TAU):
        if pred != pred:
            pred, pred_t = fabs(c), t
        else:
            dt = t - pred_t
            pred += _min1(dt / FORCE_TAU) * (fabs(c) - pred)
            pred_t = t
            measured = sqrt(s.fx * s.fx + s.fy * s.fy)
            if pred < STRAIGHT:
                g_ref = g_ref + _min1(dt / G_REF_TAU) * (measured - g_ref)
            bad = fabs(measured - sqrt(g_ref * g_ref + pred * pred)) > s.limit
            if bad == force_bad:
                since = NAN
            elif since != since:
                since = t
            elif t - since >= FORCE_PERSIST:
                return False  # the verdict changes (and may be counted): the object's method
    if not (t < s.hold_until or force_bad) and fabs(c) > s.max_lat:
        return False  # implausible: counted by the object
    s.phi_lp, s.phi_t = lp, t
    s.pred, s.pred_t, s.g_ref, s.mismatch_since = pred, pred_t, g_ref, since
    if t < s.hold_until or force_bad:
        _off(s)
        return True
    sin_t = sin(theta * DEG) if theta == theta else 0.0
    b = c / G - s.j * r * r * sin_t  # V5
    beta = atan(b)
    fs = sqrt(1.0 + b * b)
    s.beta, s.beta_rad, s.stiffness = beta * RAD, beta, fs
    # _SecondOrderLP.step(t, beta, fs)
    if not s.lstarted:
        s.ly, s.lz, s.lu, s.lt, s.lstarted = beta, 0.0, beta, t, True
    else:
        h = t - s.lt
        if h > 0.0:
            a = 0.25 * h * h * fs + 0.5 * h * s.k
            d = s.l + a
            if d <= 0.0:
                s.ly, s.lz = beta, 0.0
            else:
                zn = (s.l * s.lz + 0.5 * h * fs * (s.lu + beta) - h * fs * s.ly - a * s.lz) / d
                s.ly = s.ly + 0.5 * h * (s.lz + zn)
                s.lz = zn
            s.lu, s.lt = beta, t
    s.beta_lp = s.ly * RAD
    s.active = True
    return True


cdef bint _speed(S* s, double t, double v):
    """TurnCompensation.on_speed's usual case; False (nothing changed) where it would count an
    implausible slope, or its window does not fit here: the object's method then."""
    cdef int first = 0, n = s.qn, i
    cdef double t0, v0, slope
    if not (t > s.v_t and v == v and fabs(v) != INFINITY):
        return True  # on_speed ignores it
    if s.q_over:
        return False
    if not (s.v_t > -INFINITY and t - s.v_t <= s.stale):
        n = 0  # stale: the window restarts
    while first < n and s.qt[first] < t - SLOPE_WINDOW:
        first += 1
    if first == n:  # the new sample is the window's oldest too
        t0, v0 = t, v
    else:
        t0, v0 = s.qt[first], s.qv[first]
    slope = (v - v0) / (t - t0) if t > t0 else 0.0
    if t - t0 >= 0.5 * SLOPE_WINDOW and fabs(slope) > s.max_rate and v > 0.0 and v0 > 0.0:
        return False
    if n - first == QN:
        return False
    for i in range(n - first):
        s.qt[i], s.qv[i] = s.qt[i + first], s.qv[i + first]
    n -= first
    s.qt[n], s.qv[n] = t, v
    s.qn = n + 1
    s.slope = slope
    s.v_t, s.v = t, v
    if v > 0.0:
        s.still_since = NAN
        s.yaw_sum, s.yaw_n = 0.0, 0
    elif s.still_since != s.still_since:
        s.still_since = t
    return True


def run_turn(object comp, const int8_t[::1] ks, const double[::1] ts, const double[::1] xs,
             const double[::1] ys, double[::1] bp, double[::1] blp, double[::1] brad, double[::1] bst,
             double[::1] abeta, uint8_t[::1] active, double[::1] speed, Py_ssize_t ip, Py_ssize_t ia):
    """Feed events (kind 0 pendulum, 1 accel, 2 speed, 3 yaw; t; value; AccelY) to ``comp``; per
    pendulum sample from row ``ip`` beta, LP(beta), beta rad, stiffness; per accel sample from
    ``ia`` beta; per event the active flag and the last speed after it."""
    cdef S s
    _load(comp, &s)
    on_v, on_r, adv = comp.on_speed, comp.on_yaw, comp.advance
    cdef Py_ssize_t e, n = ks.shape[0]
    cdef int kind
    cdef double t, x, dt, m, w
    for e in range(n):
        kind = ks[e]
        t = ts[e]
        x = xs[e]
        if kind == P:
            if not _advance(&s, t, x):
                _store(comp, &s)
                adv(t, x)
                _load(comp, &s)
            bp[ip], blp[ip], brad[ip], bst[ip] = s.beta, s.beta_lp, s.beta_rad, s.stiffness
            ip += 1
        elif kind == A:  # on_accel
            if s.limit > 0.0 and t > s.a_t:
                if s.a_t == -INFINITY or t - s.a_t > s.stale:
                    s.fx, s.fy = x, ys[e]
                    s.a_start = t
                else:
                    dt = t - s.a_t
                    m = t - s.a_start
                    m = m if m < FORCE_TAU else FORCE_TAU  # min(FORCE_TAU, m)
                    w = _min1(dt / m)
                    s.fx += w * (x - s.fx)
                    s.fy += w * (ys[e] - s.fy)
                s.a_t = t
            abeta[ia] = s.beta
            ia += 1
        elif kind == V:
            if not _speed(&s, t, x):
                _store_inputs(comp, &s)
                on_v(t, x)
                _load_inputs(comp, &s)
        elif t > s.r_t and fabs(x) < s.yaw_fs:  # on_yaw, in range (saturated: the object's)
            s.r_t, s.r = t, x
            if s.still_since == s.still_since and t - s.still_since >= STANDSTILL and t - s.v_t <= s.stale:
                s.yaw_sum += x  # standing still: the yaw gyro reads its bias
                s.yaw_n += 1
                s.yaw_bias = s.yaw_sum / s.yaw_n
        else:
            _store_inputs(comp, &s)
            on_r(t, x)
            _load_inputs(comp, &s)
        active[e] = s.active
        speed[e] = s.v
    _store(comp, &s)
