"""The ``adaptive`` primary's measurement over a calibration segment, for the pendulum fit.

``adaptive`` measures theta = phi + psi with psi from
:class:`~tiltcan.estimation.adaptive.NonlinearPendulum` (the model not linearised in psi),
driven by the bias-corrected gyro rate. The linear model the ``kalman`` primary measures
(:class:`~tiltcan.estimation.pendulum_model.PendulumModel`) is fitted through the batch twins;
fitted on a log whose resonant swing is large, its inertia absorbs the sin psi ~ psi error
(light-long rig, noise-free 10 s calibration log: linear fit +1.4 % inertia, this fit -0.1 %;
docs/estimators.md, "Calibration"). So when ``adaptive`` is the primary the pendulum group is
refined on this measurement, the one its filter is fed.

What is run is the estimator's own :class:`NonlinearPendulum`, one ``step`` per used gyro
sample (no copy of its arithmetic), with what :class:`~tiltcan.estimation.adaptive.AdaptiveTilt`
gives it: the newest encoder angle at each gyro sample (the same float object per encoder
sample, so its cos/sin are computed once, as live), the gyro's gap flag by the bank's rule
(the first sample, and each more than ``gap_s`` after the previous one), and the rate minus
the gyro bias.

The bias is a nuisance here, and it is taken from the reference, not from a filter: per log,
the constant rate the gyro integrates over the scored span that the potentiometer did not
move, b = (integral of GyroRate dt - delta PotAngle) / T. A filter's running estimate
wobbles under vibration (the Kalman filter's on light-long's idle calibration log: 0.11 deg/s
standard deviation about 0.402), and the lightly damped model turns that wobble into swing
the pendulum never made: driven by it, the fit's residual was 0.286 deg instead of 0.099 and
the lever came out -2.1 % (seed 1; 10 seeds: -2.1 to +0.9 %). Driven by the constant, the
same log gives lever -0.07 %, inertia +0.06 % (the true bias, 0.4 deg/s, gives the same fit).
A constant suits a calibration log of seconds to a minute: the bias walks 0.005 deg/s/sqrt(s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tiltcan.calibration.data import Segment
from tiltcan.calibration.evaluate import SETTLE_S, scored
from tiltcan.estimation.adaptive import NonlinearPendulum
from tiltcan.estimation.algorithms import RAD
from tiltcan.estimation.settings import EstimationSettings, PendulumSettings

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Drive:
    """What the pendulum parameters do not change: the model's inputs per used gyro sample,
    and where each potentiometer sample reads the measurement."""

    t: list[float]  # gyro sample times, s
    rate: list[float]  # bias-corrected rate, deg/s
    phi: list[float]  # the newest encoder angle at each gyro sample (nan: none yet)
    gap: list[bool]  # GyroChannel's gap rule
    tick_gyro: NDArray[np.int64]  # per pot sample: the last gyro sample read (-1: none)
    tick_phi: Array  # per pot sample: the newest encoder angle (nan: none)


def drive(seg: Segment, settings: EstimationSettings) -> Drive:
    """The model's inputs over ``seg`` (``settings``: the gap rule), the bias from the reference."""
    gok = np.isfinite(seg.gyro_t) & np.isfinite(seg.gyro)
    pok = np.isfinite(seg.pendulum_t) & np.isfinite(seg.pendulum)
    gt, g = seg.gyro_t[gok], seg.gyro[gok]
    pt, phi = seg.pendulum_t[pok], seg.pendulum[pok]
    bias = reference_bias(seg, gt, g)
    # at equal stamps the encoder sample is fed first (evaluate.events' order): side="right"
    at = np.searchsorted(pt, gt, side="right") - 1
    phis = phi.tolist()
    nan = math.nan
    phi_g = [phis[i] if i >= 0 else nan for i in at.tolist()]  # one float object per encoder sample
    prev = np.concatenate(([-np.inf], gt[:-1]))
    gap = (gt - prev > settings.gap_s).tolist()
    tick_gyro = np.searchsorted(gt, seg.pot_t, side="right") - 1
    tick_p = np.searchsorted(pt, seg.pot_t, side="right") - 1
    tick_phi = np.where(tick_p >= 0, phi[np.maximum(tick_p, 0)] if phi.size else np.nan, np.nan)
    return Drive(gt.tolist(), (g - bias).tolist(), phi_g, gap, tick_gyro.astype(np.int64), tick_phi)


def reference_bias(seg: Segment, gt: Array, g: Array) -> float:
    """The gyro's constant bias over ``seg``'s scored span, deg/s: (integral of the rate -
    the potentiometer's change) / the time (module docstring). 0 with too little data."""
    ok = np.isfinite(seg.pot_t) & np.isfinite(seg.pot)
    pt, pot = seg.pot_t[ok], seg.pot[ok]
    if pt.size < 2 or gt.size < 2:
        return 0.0
    inside = (gt >= pt[0] + SETTLE_S) & (gt <= pt[-1])
    t, r = gt[inside], g[inside]
    if t.size < 2 or not t[-1] > t[0]:
        return 0.0
    turned = float(np.sum(0.5 * (r[1:] + r[:-1]) * np.diff(t)))  # trapezoid, deg
    moved = float(np.interp(t[-1], pt, pot) - np.interp(t[0], pt, pot))
    return (turned - moved) / float(t[-1] - t[0])


def psi_trace(d: Drive, pendulum: PendulumSettings) -> Array:
    """psi (deg) after each gyro sample: the estimator's own model stepped over ``d``."""
    model = NonlinearPendulum(pendulum)
    step = model.step
    out: list[float] = []
    keep = out.append
    for t, u, phi, gap in zip(d.t, d.rate, d.phi, d.gap):
        step(t, u, phi, gap)
        keep(model.psi)
    return np.asarray(out, dtype=np.float64) * RAD


def measurement(d: Drive, pendulum: PendulumSettings) -> Array:
    """theta = phi + psi (deg) at each potentiometer sample (nan before both inputs)."""
    psi = psi_trace(d, pendulum)
    if not psi.size:
        return np.full(d.tick_gyro.size, np.nan)
    at = d.tick_gyro
    return np.where(at >= 0, d.tick_phi + psi[np.maximum(at, 0)], np.nan)


def rms_errors(segs: Sequence[Segment], drives: Sequence[Drive], pendulums: Sequence[PendulumSettings],
               mount_offset: float = 0.0, min_coverage: float = 0.9) -> Array:
    """Eq. 23 for the measurement per pendulum setting, over every log's scored samples
    (:func:`~tiltcan.calibration.evaluate.scored`), shape (m,); +inf below ``min_coverage``.
    ``mount_offset`` (deg) is subtracted from the measurement, as from every output angle
    (``estimation.mount_offset``; the linear stage's batch twins do the same)."""
    sq = np.zeros(len(pendulums))
    count = np.zeros(len(pendulums))
    total = 0
    for seg, d in zip(segs, drives):
        keep = scored(seg)
        total += int(keep.sum())
        for i, p in enumerate(pendulums):
            err = (measurement(d, p)[keep] - mount_offset) - seg.pot[keep]
            ok = np.isfinite(err)
            sq[i] += float(np.sum(err[ok] ** 2))
            count[i] += int(ok.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(sq / count)
    return np.where(count >= min_coverage * max(total, 1), rms, np.inf)
