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
    k, l, m, n = (P[:, i : i + 1] for i in range(4))
    arg = (k * p["phi_d"] + l * p["phi_dd"] + m * p["g_d"]) * DEG  # eq. 30, inside asin
    return p["phi"] + np.arcsin(np.clip(arg, -1.0, 1.0)) * RAD + n * p["rate"]  # eq. 30


def model_psi(w: Window, P: Array) -> Array:
    """The pendulum model's psi (deg) for each row [damping, inertia, lever] of P, at the pendulum samples."""
    g, pt = w.gyro, w.pendulum["t"]
    gt = g["t"]
    if len(gt) < 3:
        return np.full((len(P), len(pt)), np.nan)
    h = float(np.median(np.diff(gt)))
    u = g["rate"] * DEG
    idx = np.searchsorted(gt, pt, side="right") - 1  # the latest gyro sample, as live
    out = np.full((len(P), len(pt)), np.nan)
    ok = idx >= 0
    for row, (damping, inertia, lever) in enumerate(P):
        b, a = signal.bilinear([lever, damping], [inertia, damping, 1.0], fs=1.0 / h)
        zi = signal.lfilter_zi(b, a) * u[0]  # steady state for the first rate (x1 = u, x2 = 0)
        y, _ = signal.lfilter(b, a, u, zi=zi)
        out[row, ok] = y[idx[ok]] * RAD
    return out


def _rms_residual(w: Window, theta: Array, residual_hz: float, score_from: float) -> Array:
    """Eq. 29 per row of ``theta``: RMS of the low-passed theta_dot - G over t > score_from.

    theta and G are first resampled onto a uniform grid at the median sample period: live
    receive timestamps come in bursts (frames read in one drain lie microseconds apart), and
    a difference over such a dt would turn quantisation into huge rates."""
    p = w.pendulum
    t = p["t"]
    if len(t) < 16:
        return np.full(len(theta), np.nan)
    h = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1], h)
    if len(grid) < 16:
        return np.full(len(theta), np.nan)
    good_t = np.all(np.isfinite(theta), axis=0) & np.isfinite(p["rate"])
    tg = t[good_t]
    if len(tg) < 16:
        return np.full(len(theta), np.nan)
    theta_g = np.stack([np.interp(grid, tg, row[good_t]) for row in theta])
    rate_g = np.interp(grid, tg, p["rate"][good_t])
    r = np.gradient(theta_g, h, axis=-1) - rate_g  # eq. 29, theta_dot_est - G
    fs = 1.0 / h
    sos = signal.butter(2, min(residual_hz, 0.45 * fs), fs=fs, output="sos")
    r = signal.sosfiltfilt(sos, r, axis=-1)
    sel = grid > score_from
    if not sel.any():
        return np.full(len(theta), np.nan)
    return np.sqrt(np.mean(r[:, sel] ** 2, axis=-1))


def alg3_cost(w: Window, P: Array | list[float], residual_hz: float, score_from: float = -np.inf) -> Array | float:
    """Eq. 29 for Algorithm 3, deg/s; P one vector [K, L, M, N] or a batch (rows)."""
    P, single = _batch(P, 4)
    c = _rms_residual(w, alg3_theta(w, P), residual_hz, score_from)
    return float(c[0]) if single else c


def model_cost(w: Window, P: Array | list[float], residual_hz: float, score_from: float = -np.inf) -> Array | float:
    """Eq. 29 for the pendulum model, deg/s; P one vector [damping, inertia, lever] or a batch."""
    P, single = _batch(P, 3)
    theta = w.pendulum["phi"] + model_psi(w, P)
    c = _rms_residual(w, theta, residual_hz, score_from)
    return float(c[0]) if single else c
