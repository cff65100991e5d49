"""Eq. 29, the live-supervision cost: F(P) = RMS(theta_dot_est(P) - G).

No reference angle exists on a vehicle, but the gyro measures the body rate: an
estimator with the right parameters gives a tilt whose derivative is the gyro's rate.
The estimators are replayed over a :class:`~tiltcan.supervision.window.Window` of the
live estimator's own signals, for a batch of parameter vectors at once (rows of P):

- Algorithm 3 (eq. 30): theta = phi + asin(K phi_d + L phi_dd + M G_d) + N G, on the
  differentiator outputs the live estimator computed (they do not depend on P), so
  the replay is exactly what ran live;
- the gyro-driven pendulum model (``tiltcan.estimation.pendulum_model``): its
  trapezoidal recursion is the bilinear transform of
  psi(s) = (K + J s) / (L s^2 + K s + 1) theta_d(s), run with scipy.signal.lfilter on
  the bias-corrected gyro (at the window's median gyro period; the live model steps by
  each actual dt), started at the steady state like the live model; theta = phi + psi.

theta_dot_est is the central difference of theta resampled onto a uniform grid at the
median pendulum period; G is the bias-corrected gyro rate at those samples, resampled alike. The residual is low-passed with a zero-phase
Butterworth filter before the RMS: a linear filter of the residual leaves the
parameters that zero it unchanged, and removes what no parameter can explain (the
encoder's differentiated quantisation, engine vibration above the pendulum's band).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from tiltcan.supervision.window import Window

Array = NDArray[np.float64]
DEG = np.pi / 180.0
RAD = 180.0 / np.pi


def _batch(P: Array | list[float], width: int) -> tuple[Array, bool]:
    P = np.asarray(P, dtype=np.float64)
    single = P.ndim == 1
    P = np.atleast_2d(P)
    if P.shape[1] != width:
        raise ValueError(f"parameter vectors must have {width} entries, got {P.shape[1]}")
    return P, single


def alg3_theta(w: Window, P: Array) -> Array:
    """Algorithm 3's tilt (deg) for each row [K, L, M, N] of P, at the window's pendulum samples."""
    p = w.pendulum
    P = np.atleast_2d(np.asarray(P, dtype=np.float64))
    k, l, m, n = (P[:, i : i + 1] for i in range(4))
    arg = (k * p["phi_d"] + l * p["phi_dd"] + m * p["g_d"]) * DEG  # eq. 30, inside asin
    return p["phi"] + np.arcsin(np.clip(arg, -1.0, 1.0)) * RAD + n * p["rate"]  # eq. 30


def tustin(damping: float, inertia: float, lever: float, fs: float) -> tuple[Array, Array]:
    """psi(s) / theta_d(s) = (lever s + damping) / (inertia s^2 + damping s + 1) by the bilinear
    transform s = 2 fs (z - 1) / (z + 1), in closed form (scipy.signal.bilinear's result, without
    its 0.4 ms of overhead per call): (b, a) with a[0] = 1."""
    c = 2.0 * fs
    lc2 = inertia * c * c
    b = np.array([lever * c + damping, 2.0 * damping, damping - lever * c])
    a = np.array([lc2 + damping * c + 1.0, 2.0 - 2.0 * lc2, lc2 - damping * c + 1.0])
    return b / a[0], a / a[0]


def _steady_state(b: Array, a: Array) -> Array:
    """lfilter's state (transposed direct form II) for a constant unit input (lfilter_zi's)."""
    y = b.sum() / a.sum()
    z1 = b[2] - a[2] * y
    return np.array([b[1] - a[1] * y + z1, z1])


def model_psi(w: Window, P: Array) -> Array:
    """The pendulum model's psi (deg) for each row [damping, inertia, lever] of P, at the pendulum samples."""
    return _ModelReplay(w).psi(np.atleast_2d(np.asarray(P, dtype=np.float64)))


class _ModelReplay:
    """What the model's replay needs of a window, computed once (nothing here depends on P)."""

    def __init__(self, w: Window) -> None:
        g, pt = w.gyro, w.pendulum["t"]
        gt = g["t"]
        self.n = len(pt)
        self.usable = len(gt) >= 3
        if not self.usable:
            return
        self.fs = 1.0 / float(np.median(np.diff(gt)))
        self.u = g["rate"] * DEG
        idx = np.searchsorted(gt, pt, side="right") - 1  # the latest gyro sample, as live
        # lfilter's output at i is finite iff every input up to i is
        finite_upto = np.cumsum(~np.isfinite(self.u)) == 0
        self.ok = (idx >= 0) & finite_upto[np.maximum(idx, 0)]
        self.idx = idx[self.ok]

    def psi(self, P: Array) -> Array:
        out = np.full((len(P), self.n), np.nan)
        if not self.usable:
            return out
        u = self.u
        for row, (damping, inertia, lever) in enumerate(P):
            b, a = tustin(damping, inertia, lever, self.fs)
            y, _ = signal.lfilter(b, a, u, zi=_steady_state(b, a) * u[0])  # steady state for the first rate
            out[row, self.ok] = y[self.idx] * RAD
        return out


class Eq29:
    """Eq. 29 on one window for one group ("alg3": rows [K, L, M, N]; "model": rows
    [damping, inertia, lever]), scored over t > ``score_from``: call it with one vector
    (-> float) or a batch of rows (-> array). Everything that does not depend on the
    parameters (the uniform grid, the gyro rate on it, the filter, the replay's indices)
    is computed once here, so a call costs only what each row needs.

    theta and G are resampled onto a uniform grid at the median pendulum period: live
    receive timestamps come in bursts (frames read in one drain lie microseconds apart),
    and a difference over such a dt would turn quantisation into huge rates."""

    def __init__(self, w: Window, group: str, residual_hz: float, score_from: float = -np.inf) -> None:
        if group not in ("alg3", "model"):
            raise ValueError(f"eq. 29: unknown group {group!r}")
        self.group, self.width = group, (4 if group == "alg3" else 3)
        self.w = w
        p = self.p = w.pendulum
        t = p["t"]
        self.usable = False
        if len(t) < 16:
            return
        h = float(np.median(np.diff(t)))
        grid = np.arange(t[0], t[-1], h)
        if len(grid) < 16:
            return
        if group == "alg3":
            good = np.isfinite(p["phi"]) & np.isfinite(p["rate"])
            for name in ("phi_d", "phi_dd", "g_d"):
                good &= np.isfinite(p[name])
        else:
            self.replay = _ModelReplay(w)
            if not self.replay.usable:
                return
            good = self.replay.ok & np.isfinite(p["phi"]) & np.isfinite(p["rate"])
        self.tg = t[good]
        sel = grid > score_from
        if len(self.tg) < 16 or not sel.any():
            return
        self.good, self.grid, self.h, self.sel = good, grid, h, sel
        self.rate_g = np.interp(grid, self.tg, p["rate"][good])
        fs = 1.0 / h
        self.sos = signal.butter(2, min(residual_hz, 0.45 * fs), fs=fs, output="sos")
        self.usable = True

    def theta(self, P: Array) -> Array:
        """theta (deg) per row of P at the window's pendulum samples (eq. 30, or phi + psi)."""
        if self.group == "alg3":
            return alg3_theta(self.w, P)
        return self.p["phi"] + self.replay.psi(P)

    def __call__(self, P: Array | list[float]) -> Array | float:
        P, single = _batch(P, self.width)
        if not self.usable:
            c = np.full(len(P), np.nan)
        else:
            theta = self.theta(P)[:, self.good]
            theta_g = np.stack([np.interp(self.grid, self.tg, row) for row in theta])
            r = np.gradient(theta_g, self.h, axis=-1) - self.rate_g  # eq. 29, theta_dot_est - G
            r = signal.sosfiltfilt(self.sos, r, axis=-1)
            c = np.sqrt(np.mean(r[:, self.sel] ** 2, axis=-1))
        return float(c[0]) if single else c


def alg3_cost(w: Window, P: Array | list[float], residual_hz: float, score_from: float = -np.inf) -> Array | float:
    """Eq. 29 for Algorithm 3, deg/s; P one vector [K, L, M, N] or a batch (rows)."""
    return Eq29(w, "alg3", residual_hz, score_from)(P)


def model_cost(w: Window, P: Array | list[float], residual_hz: float, score_from: float = -np.inf) -> Array | float:
    """Eq. 29 for the pendulum model, deg/s; P one vector [damping, inertia, lever] or a batch."""
    return Eq29(w, "model", residual_hz, score_from)(P)
