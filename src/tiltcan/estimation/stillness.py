"""Still fusion for ``adaptive`` (issue 10): while the body does not rotate, the tilt is a
constant, so the best estimate is an average over the whole still period.

Stillness is a property of rotation, which only the gyro measures. It begins when the
mean rates of ``settle_blocks`` blocks (``block_s`` each) agree to ``rate_tol`` and with
the Kalman filter's bias (to ``rate_tol`` or 3 sigma); it lasts while each block's mean
rate stays within ``rate_tol`` of the still bias and the bias-corrected gyro has not
turned the body by more than ``angle_tol`` since the last block (checked per sample).
Vibration (the pivot's translation) does not rotate the body and does not end it.
A slow drift the gyro cannot tell from its bias ends it through the pendulum: the
filter's block mean leaving its still mean by 4x its spread about a straight line (a
steady drift is the line) + ``DRIFT_DEG`` for ``DRIFT_BLOCKS`` blocks in a row. Over the still
period of length T:

* the gyro's mean is its bias (the true rate is 0);
* the calibrated accelerometer (offsets removed; components averaged, then eq. 1) is the
  tilt. Its error variance: white noise (density n, as an angle n/|f|) ``n^2 / (2 T)``;
  vibration, which has no content below a few Hz, leaks into a uniform mean as 1/T
  (measured by the spread of the 0.1 s block means beyond their white part) and into a
  Hann-tapered mean of the blocks as ~1/T^3 for 1.5x the white variance: the smaller is
  used; plus the calibration's standard error of the offsets;
* the filter's own estimate (gyro + pendulum model), averaged once the filter knows the
  bias (``max_bias_sigma``): it keeps the pendulum's quantisation and friction dead band
  (``pendulum_floor``) when nothing dithers the encoder, and in vibration an offset of
  about its own jitter (the swing rectifies), which no averaging removes.

The output is their inverse-variance mean. The bias-corrected gyro's turn since the last
block is not added to it: while still the true rate is 0, so that turn is the gyro's
angle random walk (n_g^2 tau / 2: 0.0008 deg RMS over a 0.1 s block at 0.005 deg/s/sqrt(Hz),
as large as the whole still estimate's error on a 16-bit encoder) and its bias drift.
It decides when stillness ends (``angle_tol``), and when it does, the filter is
re-seeded with the still estimate plus that turn and the still bias. Without a
calibration (``accel.calibrated`` false) only the filter's own average is used.
"""

from __future__ import annotations

import math
from collections import deque

from tiltcan.estimation.algorithms import RAD, accel_tilt
from tiltcan.estimation.settings import AccelSettings, StillSettings

DRIFT_DEG = 0.02  # the filter's block mean may leave its still mean by 4x its jitter + this
DRIFT_BLOCKS = 3  # ... for this many blocks in a row
MIN_TRUST_S = 2.0  # the accelerometer alone, and a re-seed of the filter, need this much still time
_NINF = -math.inf
HANN_BLOCKS = 600  # the tapered mean spans at most this many blocks (60 s of 0.1 s)


class StillFusion:
    """Feed :meth:`on_accel` and :meth:`on_gyro`; read :attr:`still`, :attr:`angle`, :attr:`bias`."""

    def __init__(self, still: StillSettings, accel: AccelSettings) -> None:
        self.beta = 0.0  # rad: the apparent vertical's tilt in a turn (set by AdaptiveTilt.on_pendulum)
        self.configure(still, accel)
        self.exit_state: tuple[float, float, float, float] | None = None
        self.reset()

    def configure(self, still: StillSettings, accel: AccelSettings) -> None:
        self.s, self.a = still, accel
        self._ox, self._oy = accel.offset_x, accel.offset_y
        self._use_accel = accel.calibrated
        self._n2 = accel.noise_density ** 2
        self._sx2, self._sy2 = accel.offset_x_sigma ** 2, accel.offset_y_sigma ** 2
        self._rate_tol, self._angle_tol = still.rate_tol, still.angle_tol
        self._block = still.block_s

    def reset(self) -> None:
        self.still = False
        self._t = -math.inf
        self._turn = 0.0  # bias-corrected gyro turn since the last block, deg
        self._blk_begin = -math.inf
        self._bg = self._bk = self._bkk = 0.0
        self._bn = 0
        self._bdt = 0.0
        self._ba = [0.0, 0.0, 0.0, 0.0]
        self._ban = 0
        self._bp = [0.0, 0.0, 0]  # the encoder's sum, sum of squares, count
        self._window: list[tuple] = []
        self._clear_period()

    def _clear_period(self) -> None:
        self._T = 0.0
        self._bm = self._bmm = 0.0  # sums of the accepted blocks' accelerometer angles
        self._nb = 0
        self._hist: deque[tuple[float, float, float]] = deque(maxlen=HANN_BLOCKS)
        self._P = [0.0, 0.0, 0]
        self._G = 0.0  # sum of rate * dt
        self._K = self._KK = 0.0
        self._kn = 0
        self._A = [0.0, 0.0, 0.0, 0.0]  # sums of ax, ay, ax^2, ay^2
        self._an = 0
        self.angle = math.nan
        self.variance = math.inf
        self.bias = math.nan
        self._kmean = math.nan
        self._drifting = 0  # blocks in a row the filter has been off its still mean
        self._K0 = 0.0  # the first block's filter mean (the regression's origin)
        self._L = [0.0] * 6  # n, sum x, x^2, k, x k, k^2 of the filter's block means (x: time)

    @property
    def uses_accel(self) -> bool:
        """False when :meth:`on_accel` does nothing (no accelerometer calibration)."""
        return self._use_accel

    def on_accel(self, ax: float, ay: float) -> None:
        if not self._use_accel:
            return
        ax -= self._ox
        ay -= self._oy
        b = self.beta
        if b:  # in a turn: rotated by beta, so that eq. 1 of the means is against the vertical
            c, sn = math.cos(b), math.sin(b)
            ax, ay = ax * c + ay * sn, ay * c - ax * sn
        a = self._ba
        a[0] += ax
        a[1] += ay
        a[2] += ax * ax
        a[3] += ay * ay
        self._ban += 1

    def on_pendulum(self, phi: float) -> None:
        """The raw encoder angle: its spread tells whether vibration dithers the quantisation."""
        p = self._bp
        p[0] += phi
        p[1] += phi * phi
        p[2] += 1

    def on_gyro(self, t: float, rate: float, bias: float, bias_var: float, kf_angle: float,
                gap: bool) -> bool:
        """One gyro sample; ``bias``/``bias_var`` and ``kf_angle`` are the filter's. True when
        stillness has just ended (the caller re-seeds the filter from :attr:`exit_state`)."""
        if gap or self._t == _NINF:
            ended = self.still
            self._exit_state()
            self.reset()
            self._t = self._blk_begin = t
            return ended
        dt = t - self._t
        self._t = t
        self._bg += rate * dt
        self._bdt += dt
        self._bk += kf_angle
        self._bkk += kf_angle * kf_angle
        self._bn += 1
        if self.still:
            self._turn += (rate - self.bias) * dt
            if abs(self._turn) > self._angle_tol:
                return self._end()
        if t - self._blk_begin < self._block:
            return False
        return self._close_block(bias, bias_var)

    def _close_block(self, bias: float, bias_var: float) -> bool:
        s = self.s
        conv = bias_var < s.max_bias_sigma ** 2  # the filter's own estimate counts once it knows the bias
        blk = (self._bdt, self._bg, self._bk if conv else 0.0, self._bkk if conv else 0.0,
               self._bn if conv else 0, *self._ba, self._ban, *self._bp)
        self._new_block()
        self._turn = 0.0
        if blk[0] <= 0.0:
            return False
        gm = blk[1] / blk[0]
        if self.still:
            drift = False
            if blk[4] and self._kn:
                km = blk[2] / blk[4]
                # the filter's wander: the spread of its block means about their straight line (a
                # steady drift is the line, not the spread); a drift persists, a wander does not
                drift = abs(km - self._kmean) > 4.0 * self._wander() + DRIFT_DEG  # the pendulum sees it
            if abs(gm - self.bias) < self._rate_tol:
                if not drift:
                    self._drifting = 0
                    self._accept(blk)
                    return False
                self._drifting += 1  # not averaged while suspect
                if self._drifting < DRIFT_BLOCKS:
                    return False
            return self._end()
        # not still: the last settle_blocks blocks at one constant rate, which agrees with the
        # filter's bias (a constant rotation at start-up is caught by the drift test above)
        w = self._window
        w.append(blk)
        if len(w) > s.settle_blocks:
            del w[0]
        if len(w) < s.settle_blocks:
            return False
        rates = [b[1] / b[0] for b in w]
        mean = sum(b[1] for b in w) / sum(b[0] for b in w)
        if max(rates) - min(rates) <= self._rate_tol and abs(mean - bias) <= max(self._rate_tol, 3.0 * math.sqrt(bias_var)):
            for b in w:
                self._accept(b)
            w.clear()
            self.still = True
        return False

    def _new_block(self) -> None:
        self._blk_begin = self._t
        self._bg = self._bk = self._bkk = 0.0
        self._bn = 0
        self._bdt = 0.0
        self._ba = [0.0, 0.0, 0.0, 0.0]
        self._ban = 0
        self._bp = [0.0, 0.0, 0]

    def _accept(self, blk: tuple) -> None:
        self._T += blk[0]
        self._G += blk[1]
        self._K += blk[2]
        self._KK += blk[3]
        self._kn += blk[4]
        A = self._A
        for i in range(4):
            A[i] += blk[5 + i]
        self._an += blk[9]
        if blk[9]:
            z = accel_tilt(blk[5], blk[6])  # the block's eq. 1
            self._bm += z
            self._bmm += z * z
            self._nb += 1
            self._hist.append((blk[5] / blk[9], blk[6] / blk[9], blk[0]))
        if blk[4]:
            km = blk[2] / blk[4] - self._K0 if self._L[0] else 0.0
            if not self._L[0]:
                self._K0 = blk[2] / blk[4]
            x = self._T - 0.5 * blk[0]  # the block's centre, s into the period
            L = self._L
            L[0] += 1.0
            L[1] += x
            L[2] += x * x
            L[3] += km
            L[4] += x * km
            L[5] += km * km
        P = self._P
        for i in range(3):
            P[i] += blk[10 + i]
        T = self._T
        self.bias = self._G / T
        theta, var = math.nan, math.inf
        if self._kn:
            k = self._K / self._kn
            var_k = max(self._KK / self._kn - k * k, 0.0)
            self._kmean = k
            theta = k
            # in vibration the pendulum's mean is off by about its own jitter (the swing rectifies):
            # no 1/T for that part
            floor2 = self.s.pendulum_floor ** 2
            if P[2] > 1:  # vibration dithers the encoder: the floor goes as the swing exceeds a count
                pm = P[0] / P[2]
                spread = max(P[1] / P[2] - pm * pm, 0.0)
                lsb2 = 12.0 * floor2
                floor2 *= lsb2 / (lsb2 + spread)
            var = v_k = floor2 + var_k
        if self._an:
            n = self._an
            mx, my = A[0] / n, A[1] / n
            f2 = mx * mx + my * my
            if f2 > 0.0:
                a_deg = accel_tilt(mx, my)  # eq. 1 on the mean specific force
                white = self._n2 / f2 * RAD * RAD / 2.0  # deg^2 s: the white part's mean has this / T
                v_a = white / T
                nb = self._nb
                if nb > 1:
                    # vibration (no content below a few Hz) in the uniform mean falls as 1/T, measured
                    # by the spread of the block means beyond their white part; a Hann-tapered mean of
                    # the blocks leaks it far less (~1/T^3) for 1.5x the white noise's variance
                    bm = self._bm / nb
                    spread = max(self._bmm / nb - bm * bm - white * nb / T, 0.0)
                    v_a += spread / (nb * nb)
                    h = self._hist
                    m = len(h)
                    v_h = 1.5 * white / sum(b[2] for b in h) + spread / (m * m * m)
                    if v_h < v_a and m > 2:
                        sx = sy = 0.0
                        c = math.pi / m
                        for i, (hx, hy, _) in enumerate(h):
                            w = math.sin(c * (i + 0.5)) ** 2
                            sx += w * hx
                            sy += w * hy
                        a_deg, v_a = accel_tilt(sx, sy), v_h
                v_a += (self._sx2 * my * my + self._sy2 * mx * mx) / (f2 * f2) * RAD * RAD  # the offsets' error
                if self._kn:
                    w = v_k / (v_k + v_a)
                    theta = k + w * (a_deg - k)
                    var = v_k * v_a / (v_k + v_a)
                elif T >= MIN_TRUST_S:
                    theta, var = a_deg, v_a
        self.angle, self.variance = theta, var

    def _wander(self) -> float:
        """RMS of the filter's block means about their least-squares line, deg."""
        n, sx, sxx, sk, sxk, skk = self._L
        if n < 3:
            return 0.0
        vxx = sxx / n - (sx / n) ** 2
        vkk = skk / n - (sk / n) ** 2
        vxk = sxk / n - sx * sk / (n * n)
        return math.sqrt(max(vkk - (vxk * vxk / vxx if vxx > 0 else 0.0), 0.0))

    def _end(self) -> bool:
        self._exit_state()
        self.still = False
        self._window.clear()
        self._clear_period()
        self._turn = 0.0
        self._new_block()
        return True

    def _exit_state(self) -> None:
        """(angle now, bias, angle variance, still time T in s) for re-seeding the filter."""
        if self.still and self._T >= MIN_TRUST_S and self.angle == self.angle:
            self.exit_state = (self.angle + self._turn, self.bias, self.variance, self._T)
        else:
            self.exit_state = None

    @property
    def output(self) -> float:
        """The still estimate now (nan when not still): the turn since the last block is noise
        while still (see the module's docstring); it enters the exit state only."""
        return self.angle if self.still else math.nan  # nan angle: not yet estimable
