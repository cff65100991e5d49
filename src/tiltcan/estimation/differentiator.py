"""Causal differentiators on irregularly timestamped samples.

Every step uses the samples' own timestamps; nothing assumes a nominal rate.

* :class:`Prefilter` -- ``order`` cascaded first-order low-pass sections, each
  discretised exactly for the actual dt with the input linear between samples.
  Group delay ``order * tau`` at low frequency, ``tau = 1 / (2 pi f_c)``.
* :class:`LocalQuadratic` -- least-squares fit of ``y = a + b tau + c tau^2`` over
  the last ``w`` samples with their real timestamps, evaluated at the newest
  sample: slope ``b + 2 c tau_n`` and curvature ``2 c``. Exact for quadratics
  whatever the jitter; no delay beyond the prefilter's. Kept as running power
  sums (O(1) per sample), rebuilt from the window every ``w`` samples so that
  rounding cannot accumulate and ``tau`` stays small.
* :class:`WindowSlope` -- eq. (22) with real timestamps,
  ``(G_k - G_{k-w}) / (t_k - t_{k-w})``: exact for straight lines, delay w/2 samples.

Gaps are the owner's business: call ``reset()`` when an input returns after a
timeout, so nothing is differentiated across the gap.
"""

from __future__ import annotations

import math


class Prefilter:
    """Cascade of first-order low-pass sections, exact per actual dt; ``hz <= 0`` = pass-through.

    Each section solves ``tau y' + y = x`` exactly for an input linear between
    samples (first-order hold): with ``e = exp(-dt / tau)`` and ``s = (x1 - x0) / dt``,
    ``y1 = x1 - tau s + (y0 - x0 + tau s) e``. A zero-order hold would turn
    timestamp jitter into noise that the differentiators then amplify.
    """

    __slots__ = ("_tau", "_order", "_y", "_x", "_t")

    def __init__(self, hz: float, order: int = 2) -> None:
        self._tau = 1.0 / (2.0 * math.pi * hz) if hz > 0.0 else 0.0
        self._order = max(1, int(order))
        self._y: list[float] = []  # output of each section
        self._x: list[float] = []  # input of each section at the previous sample
        self._t = 0.0

    @property
    def delay_s(self) -> float:
        """Low-frequency group delay, s (``order * tau``)."""
        return self._order * self._tau

    def reset(self) -> None:
        self._y = []

    def step(self, t: float, x: float) -> float:
        """Filter one sample taken at time ``t`` (s); returns the filtered value."""
        tau = self._tau
        if tau == 0.0:
            return x
        y = self._y
        if not y:  # start at rest on the first sample: no start-up transient
            self._y = [x] * self._order
            self._x = [x] * self._order
            self._t = t
            return x
        dt = t - self._t
        self._t = t
        e = math.exp(-dt / tau)
        xs = self._x
        v = x
        for i in range(self._order):
            x0 = xs[i]
            ts = tau * (v - x0) / dt
            yi = v - ts + (y[i] - x0 + ts) * e
            xs[i] = v
            y[i] = yi
            v = yi
        return v


class LocalQuadratic:
    """Slope and curvature at the newest sample of a least-squares quadratic over ``w`` samples."""

    __slots__ = ("_w", "_t", "_y", "_i", "_n", "_since", "_t0", "_y0",
                 "_s0", "_s1", "_s2", "_s3", "_s4", "_r0", "_r1", "_r2", "_tn")

    def __init__(self, window: int) -> None:
        self._w = max(3, int(window))  # a quadratic needs three points
        self.reset()

    def reset(self) -> None:
        w = self._w
        self._t = [0.0] * w
        self._y = [0.0] * w
        self._i = 0  # next slot to write
        self._n = 0  # samples held
        self._since = 0
        self._t0 = self._y0 = 0.0  # reference of the running sums
        self._s0 = self._s1 = self._s2 = self._s3 = self._s4 = 0.0
        self._r0 = self._r1 = self._r2 = 0.0
        self._tn = 0.0

    @property
    def ready(self) -> bool:
        """True once the window is full."""
        return self._n >= self._w

    def push(self, t: float, y: float) -> None:
        w, i = self._w, self._i
        if self._n == w:  # drop the oldest sample from the sums
            u = self._t[i] - self._t0
            v = self._y[i] - self._y0
            u2 = u * u
            self._s0 -= 1.0
            self._s1 -= u
            self._s2 -= u2
            self._s3 -= u2 * u
            self._s4 -= u2 * u2
            self._r0 -= v
            self._r1 -= v * u
            self._r2 -= v * u2
        else:
            self._n += 1
        self._t[i] = t
        self._y[i] = y
        self._i = (i + 1) % w
        self._tn = t
        self._since += 1
        if self._since >= w or self._n == 1:
            self._rebuild(t, y)
            return
        u = t - self._t0
        v = y - self._y0
        u2 = u * u
        self._s0 += 1.0
        self._s1 += u
        self._s2 += u2
        self._s3 += u2 * u
        self._s4 += u2 * u2
        self._r0 += v
        self._r1 += v * u
        self._r2 += v * u2

    def _rebuild(self, t0: float, y0: float) -> None:
        """Recompute the sums exactly from the window, referenced to the newest sample."""
        self._since = 0
        self._t0, self._y0 = t0, y0
        s0 = s1 = s2 = s3 = s4 = r0 = r1 = r2 = 0.0
        ts, ys = self._t, self._y
        start = self._i - self._n
        for k in range(start, self._i):
            u = ts[k] - t0
            v = ys[k] - y0
            u2 = u * u
            s0 += 1.0
            s1 += u
            s2 += u2
            s3 += u2 * u
            s4 += u2 * u2
            r0 += v
            r1 += v * u
            r2 += v * u2
        self._s0, self._s1, self._s2, self._s3, self._s4 = s0, s1, s2, s3, s4
        self._r0, self._r1, self._r2 = r0, r1, r2

    def derivatives(self) -> tuple[float, float]:
        """(slope, curvature) of the fit at the newest sample; (nan, nan) if not computable."""
        s0, s1, s2, s3, s4 = self._s0, self._s1, self._s2, self._s3, self._s4
        r0, r1, r2 = self._r0, self._r1, self._r2
        m0 = s2 * s4 - s3 * s3
        m1 = s1 * s4 - s2 * s3
        m2 = s1 * s3 - s2 * s2
        det = s0 * m0 - s1 * m1 + s2 * m2
        if self._n < 3 or det == 0.0:
            return math.nan, math.nan
        # Cramer's rule for the normal equations [[s0 s1 s2][s1 s2 s3][s2 s3 s4]] (a b c) = (r0 r1 r2)
        db = s0 * (r1 * s4 - s3 * r2) - r0 * m1 + s2 * (s1 * r2 - r1 * s2)
        dc = s0 * (s2 * r2 - r1 * s3) - s1 * (s1 * r2 - r1 * s2) + r0 * m2
        b = db / det
        c = dc / det
        u = self._tn - self._t0
        return b + 2.0 * c * u, 2.0 * c


class WindowSlope:
    """Eq. (22) with real timestamps: (G_k - G_{k-w}) / (t_k - t_{k-w})."""

    __slots__ = ("_w", "_t", "_y", "_i", "_n")

    def __init__(self, window: int) -> None:
        self._w = max(1, int(window))
        self.reset()

    def reset(self) -> None:
        self._t = [0.0] * (self._w + 1)
        self._y = [0.0] * (self._w + 1)
        self._i = 0
        self._n = 0

    def push(self, t: float, y: float) -> float:
        """Add a sample; returns the slope over the last ``w`` intervals (nan until full)."""
        size = self._w + 1
        i = self._i
        self._t[i] = t
        self._y[i] = y
        self._i = (i + 1) % size
        if self._n < size:
            self._n += 1
            if self._n < size:
                return math.nan
        j = self._i  # the oldest sample, w intervals back
        dt = t - self._t[j]
        if dt <= 0.0:
            return math.nan
        return (y - self._y[j]) / dt
