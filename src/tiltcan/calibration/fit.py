"""Fit the estimators' parameters against the potentiometer (paper section IV, eq. 23-28).

Every cost simulates the estimator that runs live (:mod:`tiltcan.calibration.evaluate`)
over the logs and scores it against PotAngle; nothing is fitted by differentiating
phi twice. Groups, fitted in this order:

``pendulum``
    damping, inertia and lever (K, L, J of the gyro-driven pendulum model) on the
    model's output theta = phi + psi_model (the Kalman filter's measurement); when the
    primary is ``adaptive`` (nonlinear), then refined from there on the model that
    estimator runs, phi + psi of the nonlinear pendulum (stage ``pendulum-nonlinear``,
    :mod:`tiltcan.calibration.nonlinear`): fitted on a large resonant swing the linear
    model's inertia absorbs sin psi ~ psi (light-long: +1.4 % inertia noise-free, and
    adaptive's TiltAngle on fresh steps 1.07-1.11x that with the true parameters over 10
    seeds; refined: 0.04 %, and 0.92-0.96x over the same seeds);
``differentiator``
    window and prefilter cut-off of Algorithms 1-3 (discrete: a grid search) on
    Algorithm 2's error with the pendulum parameters just fitted;
``kalman`` (opt-in)
    the Kalman filter's measurement and gyro noise on its own error over the even 0.5 s
    blocks of each log, kept only if the odd (held-out) blocks improve too;
``alg3``
    Algorithm 3's K, L, M, N on Algorithm 3's error, started from the exact
    coefficients for the fitted pendulum (damping, inertia, lever - inertia, 0).
``accel`` (opt-in)
    the accelerometer's offsets by linear least squares over the still windows of
    holds at several angles (:mod:`tiltcan.calibration.accel`); used by ``adaptive``.

The optimiser minimises eq. 23 squared (the mean square error): the same minimiser,
and near a small minimum the RMS is a hyperbola whose finite-difference Hessian is
poor at any practical dp, while the mean square is close to a quadratic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

import dataclasses

from tiltcan.calibration import nonlinear
from tiltcan.calibration.accel import AccelFit, fit_accel
from tiltcan.calibration.data import CalibrationError, Segment
from tiltcan.calibration.evaluate import rms_errors, with_values
from tiltcan.calibration.optimize import OptimResult, newton_fd, scipy_fit
from tiltcan.estimation.settings import EstimationSettings

GROUPS = ("pendulum", "differentiator", "kalman", "alg3", "accel")  # the order they are fitted in
DEFAULT_GROUPS = ("pendulum", "differentiator", "alg3")  # kalman is opt-in (docs/estimators.md)
METHODS = ("newton", "scipy")
REPORTED = ("accel", "pendulum", "alg1", "alg2", "alg3", "model", "kalman")  # RMS before/after

# (key, lower, upper, dp): bounds are physical (a pendulum has damping, inertia >= 0);
# dp ~ 0.2 % of a typical value, the finite-difference increment of eq. 25-28.
_PENDULUM = (("pendulum.damping", 1e-4, 1.0, 1e-4), ("pendulum.inertia", 1e-4, 0.1, 2e-5),
             ("pendulum.lever", 0.0, 0.2, 1e-4))
_ALG3 = (("alg3.k", -1.0, 1.0, 1e-4), ("alg3.l", -0.1, 0.1, 2e-5), ("alg3.m", -0.1, 0.1, 2e-5),
         ("alg3.n", -0.5, 0.5, 1e-5))
# Newton stops when the mean square error changes by less than this, relative: below it the
# finite-difference gradient is at the cost's numerical noise (measured: ~1e-6 on a 10 s log)
NEWTON_TOL = 1e-5
# Kalman noise (fitted in log space; TiltAngle's error) on the even 0.5 s blocks of each log:
# kept only if it also lowers the error on the odd (held-out) blocks, which the fit did not see
_KALMAN = (("kalman.measurement_noise", 0.01, 20.0, 0.05), ("kalman.gyro_noise", 1e-3, 10.0, 0.05))
WINDOWS = (8, 12, 16, 24, 32)
PREFILTERS_HZ = (0.0, 4.0, 6.0, 10.0, 15.0)

# excitation: below these the log cannot identify the pendulum's dynamics
MIN_POT_SPAN_DEG = 2.0
MIN_RATE_RMS_DPS = 2.0
MIN_SCORED_SAMPLES = 200
MOTION_HINT = ("record 10 s or more of tilt motion with the potentiometer connected: a sweep "
               "through the pendulum's resonance (e.g. `tiltcan simulate --scenario chirp`) or tilt steps "
               "of 10 deg or more")


# resonance excitation: the share of the tilt rate's power below 2 f_n that lies within
# [0.5 f_n, 2 f_n] (f_n from the fitted inertia). Inertia and lever act on the pendulum
# only near and above its resonance. Measured (3 rigs, 10 s): calibration/chirp 0.996-1.0,
# steps 0.027-0.20 (fits 4-6 % off), sigmoid 0.012-0.10 (13-23 % off), 0.5 Hz sine and
# rider lean 0.000 (80-380 % off).
REFUSE_EXCITATION = 0.01
WEAK_EXCITATION = 0.05


def resonance_excitation(segs: Sequence[Segment], inertia: float) -> tuple[float, float]:
    """(f_n in Hz, the share of GyroRate power below 2 f_n within [0.5 f_n, 2 f_n])."""
    fn = 1.0 / (2.0 * np.pi * np.sqrt(max(inertia, 1e-12)))  # L psi_dd + psi: omega_n = 1/sqrt(L)
    band = low = 0.0
    for seg in segs:
        t, g = seg.gyro_t, seg.gyro
        if t.size < 16:
            continue
        dt = float(np.median(np.diff(t)))
        x = np.interp(t[0] + dt * np.arange(t.size), t, g)
        x = (x - x.mean()) * np.hanning(x.size)
        p = np.abs(np.fft.rfft(x)) ** 2
        f = np.fft.rfftfreq(x.size, dt)
        band += float(p[(f >= 0.5 * fn) & (f <= 2.0 * fn)].sum())
        low += float(p[f <= 2.0 * fn].sum())
    return fn, band / low if low > 0 else 0.0


@dataclass(frozen=True)
class Stage:
    group: str
    keys: tuple[str, ...]
    before: float  # eq. 23, deg
    after: float
    result: OptimResult | None  # None for the grid search
    evaluations: int


@dataclass
class Calibration:
    settings: EstimationSettings
    initial: EstimationSettings
    method: str
    stages: list[Stage] = field(default_factory=list)
    rms_before: dict[str, float] = field(default_factory=dict)
    rms_after: dict[str, float] = field(default_factory=dict)
    natural_hz: float = float("nan")
    excitation: float = float("nan")  # see resonance_excitation
    accel: AccelFit | None = None
    # eq. 23 of the model the primary runs, at the initial and at the fitted parameters, when that is
    # not the first stage's (adaptive's nonlinear model): what [meta] cost_before/after_deg report
    primary_cost: tuple[str, float, float] | None = None

    @property
    def iterations(self) -> int:
        return sum(s.result.iterations for s in self.stages if s.result is not None)

    @property
    def evaluations(self) -> int:
        return sum(s.evaluations for s in self.stages)


def check_observable(segs: Sequence[Segment]) -> None:
    """Refuse logs that cannot identify the parameters (CalibrationError says what to record)."""
    for seg in segs:
        if seg.pot_t.size == 0:
            raise CalibrationError(f"{seg.name}: no PotAngle frames: calibration needs the rig's "
                                   f"potentiometer as the reference; {MOTION_HINT}")
        for name, t in (("PendulumAngle", seg.pendulum_t), ("GyroRate", seg.gyro_t)):
            if t.size < 2:
                raise CalibrationError(f"{seg.name}: no usable {name} frames ({seg.frames} frames read, "
                                       f"{seg.rejected} rejected); {MOTION_HINT}")
    pot = np.concatenate([s.pot for s in segs])
    rate = np.concatenate([s.gyro - np.median(s.gyro) for s in segs])
    span = float(np.percentile(pot, 99) - np.percentile(pot, 1))
    rate_rms = float(np.sqrt(np.mean(rate * rate)))
    if span < MIN_POT_SPAN_DEG and rate_rms < MIN_RATE_RMS_DPS:
        raise CalibrationError(
            f"{', '.join(s.name for s in segs)}: static log (PotAngle spans {span:.2f} deg, gyro rate "
            f"RMS {rate_rms:.2f} deg/s): no excitation to identify the pendulum; {MOTION_HINT}")
    n = sum(int((s.pot_t >= s.pot_t[0] + 1.0).sum()) for s in segs)
    if n < MIN_SCORED_SAMPLES:
        raise CalibrationError(f"only {n} PotAngle samples after the first second (need "
                               f"{MIN_SCORED_SAMPLES}); {MOTION_HINT}")


def _mse_cost(segs: Sequence[Segment], base: EstimationSettings, keys: Sequence[str], name: str,
              log_space: bool = False, part: str = "all"):
    def cost(p: NDArray[np.float64]) -> NDArray[np.float64]:
        pts = np.exp(np.atleast_2d(p)) if log_space else np.atleast_2d(p)
        rms = rms_errors(segs, [with_values(base, keys, row) for row in pts], [name], part=part)[:, 0]
        return rms * rms  # eq. 23, squared (module docstring)
    return cost


def fits_nonlinear(s: EstimationSettings) -> bool:
    """The pendulum group is refined on the nonlinear model when the primary runs it."""
    return s.primary == "adaptive" and s.adaptive.nonlinear


def _nonlinear_cost(segs: Sequence[Segment], base: EstimationSettings
                    ) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """Eq. 23 squared of the adaptive primary's measurement (:mod:`tiltcan.calibration.nonlinear`)
    for a batch of (damping, inertia, lever)."""
    drives = [nonlinear.drive(seg, base) for seg in segs]

    def cost(p: NDArray[np.float64]) -> NDArray[np.float64]:
        pend = [dataclasses.replace(base.pendulum, damping=float(d), inertia=float(i), lever=float(j))
                for d, i, j in np.atleast_2d(p)]
        rms = nonlinear.rms_errors(segs, drives, pend, base.mount_offset)
        return rms * rms  # eq. 23, squared (module docstring)
    return cost


def _minimise(method: str, segs: Sequence[Segment], base: EstimationSettings,
              spec: Sequence[tuple[str, float, float, float]], start: Sequence[float], name: str,
              group: str, cost: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None
              ) -> tuple[EstimationSettings, Stage]:
    """Fit ``spec``'s keys on ``name``'s eq. 23 (or on ``cost``, the mean square error of
    a parameter batch, when given) from ``start``."""
    keys = tuple(s[0] for s in spec)
    lo = np.array([s[1] for s in spec])
    hi = np.array([s[2] for s in spec])
    dp = np.array([s[3] for s in spec])
    cost = cost or _mse_cost(segs, base, keys, name)
    x0 = np.clip(np.asarray(start, dtype=float), lo, hi)
    if method == "newton":
        res = newton_fd(cost, x0, lo, hi, dp=dp, max_iter=40, tol=NEWTON_TOL, xtol=0.05)
    else:
        res = scipy_fit(cost, x0, lo, hi, dp=dp, max_iter=100, tol=1e-10)
    if not np.isfinite(res.initial_cost) and not np.isfinite(res.cost):
        raise CalibrationError(f"{name} has no value on the log (asin out of range or inputs missing); "
                               f"{MOTION_HINT}")
    if res.singular:
        raise CalibrationError(
            f"the {group} parameters ({', '.join(k.split('.')[1] for k in keys)}) are not identifiable "
            f"from these logs (finite-difference Hessian singular, condition {res.condition:.3g}); "
            f"{MOTION_HINT}")
    best = res.x if res.cost <= res.initial_cost else x0
    fitted = with_values(base, keys, best)
    stage = Stage(group, keys, float(np.sqrt(res.initial_cost)), float(np.sqrt(min(res.cost, res.initial_cost))),
                  res, res.evaluations)
    return fitted, stage


def _grid_differentiator(segs: Sequence[Segment], base: EstimationSettings) -> tuple[EstimationSettings, Stage]:
    keys = ("differentiator.window", "differentiator.prefilter_hz")
    grid = [(w, f) for w in WINDOWS for f in PREFILTERS_HZ]
    d = base.differentiator
    if (d.window, d.prefilter_hz) not in grid:
        grid.insert(0, (d.window, d.prefilter_hz))
    candidates = [with_values(base, keys, (w, f)) for w, f in grid]
    rms = rms_errors(segs, [base, *candidates], ["alg2"])[:, 0]
    i = int(np.argmin(rms[1:]))
    best = candidates[i] if rms[1 + i] < rms[0] else base
    return best, Stage("differentiator", keys, float(rms[0]), float(min(rms[0], rms[1 + i])), None, len(rms))


def _fit_kalman(method: str, segs: Sequence[Segment], base: EstimationSettings) -> tuple[EstimationSettings, Stage]:
    """Measurement and gyro noise on the Kalman filter's error over the even 0.5 s blocks of each
    log; kept only if the held-out odd blocks improve too."""
    keys = tuple(k[0] for k in _KALMAN)
    lo = np.log([k[1] for k in _KALMAN])
    hi = np.log([k[2] for k in _KALMAN])
    dp = np.array([k[3] for k in _KALMAN])
    x0 = np.clip(np.log([base.kalman.measurement_noise, base.kalman.gyro_noise]), lo, hi)
    cost = _mse_cost(segs, base, keys, "kalman", log_space=True, part="fit")
    if method == "newton":
        res = newton_fd(cost, x0, lo, hi, dp=dp, max_iter=40, tol=NEWTON_TOL, xtol=0.05)
    else:
        res = scipy_fit(cost, x0, lo, hi, dp=dp, max_iter=100, tol=1e-10)
    fitted = with_values(base, keys, np.exp(res.x))
    held = rms_errors(segs, [base, fitted], ["kalman"], part="holdout")[:, 0]
    keep = bool(held[1] < held[0] and res.cost <= res.initial_cost)
    stage = Stage("kalman", keys, float(held[0]), float(held[1] if keep else held[0]), res, res.evaluations)
    return (fitted if keep else base), stage


def calibrate(segs: Sequence[Segment], initial: EstimationSettings, method: str = "newton",
              groups: Sequence[str] = DEFAULT_GROUPS,
              on_stage: Callable[[str], None] | None = None) -> Calibration:
    """Fit ``groups`` (in the order of :data:`GROUPS`) starting from ``initial``.

    ``on_stage(name)`` is called as each group's fit starts (for a progress bar).
    """
    stage_started = on_stage or (lambda name: None)
    if method not in METHODS:
        raise CalibrationError(f"unknown method {method!r} (choose from: {', '.join(METHODS)})")
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        raise CalibrationError(f"--fit: unknown group {unknown[0]!r} (choose from: {', '.join(GROUPS)})")
    check_observable(segs)
    cal = Calibration(initial, initial, method)
    reported = REPORTED + (("adaptive",) if initial.primary == "adaptive" else ())  # nan unless primary
    before = rms_errors(segs, [initial], reported)[0]
    cal.rms_before = dict(zip(reported, map(float, before)))
    s = initial
    if "pendulum" in groups:
        stage_started("pendulum")
        p = s.pendulum
        s, stage = _minimise(method, segs, s, _PENDULUM, (p.damping, p.inertia, p.lever), "model", "pendulum")
        cal.stages.append(stage)
        cal.natural_hz, cal.excitation = resonance_excitation(segs, s.pendulum.inertia)
        if cal.excitation < REFUSE_EXCITATION:
            raise CalibrationError(
                f"too little motion near the pendulum's resonance to identify inertia and lever (f_n "
                f"{cal.natural_hz:.2f} Hz; {cal.excitation:.1%} of the tilt rate's power below 2 f_n lies in "
                f"0.5-2 f_n, need {REFUSE_EXCITATION:.0%}); {MOTION_HINT}")
        if fits_nonlinear(s):  # refined on the model the primary runs, from the linear fit
            p, q = s.pendulum, initial.pendulum
            cost = _nonlinear_cost(segs, s)
            s, stage = _minimise(method, segs, s, _PENDULUM, (p.damping, p.inertia, p.lever),
                                 "the adaptive primary's nonlinear model", "pendulum-nonlinear", cost=cost)
            cal.stages.append(stage)
            start = float(np.sqrt(cost(np.array([q.damping, q.inertia, q.lever]))[0]))
            cal.primary_cost = ("nonlinear pendulum model (adaptive)", start, stage.after)
            cal.natural_hz, cal.excitation = resonance_excitation(segs, s.pendulum.inertia)
    if "differentiator" in groups:
        stage_started("differentiator")
        s, stage = _grid_differentiator(segs, s)
        cal.stages.append(stage)
    if "kalman" in groups:
        stage_started("kalman")
        s, stage = _fit_kalman(method, segs, s)
        cal.stages.append(stage)
    if "alg3" in groups:
        stage_started("alg3")
        p = s.pendulum
        start = (p.damping, p.inertia, p.lever - p.inertia, 0.0) if "pendulum" in groups else (
            s.alg3.k, s.alg3.l, s.alg3.m, s.alg3.n)
        s, stage = _minimise(method, segs, s, _ALG3, start, "alg3", "alg3")
        cal.stages.append(stage)
    if "accel" in groups:
        stage_started("accel")
        fit = fit_accel(segs)
        s = dataclasses.replace(s, accel=dataclasses.replace(
            s.accel, offset_x=fit.offset_x, offset_y=fit.offset_y, offset_x_sigma=max(fit.offset_x_sigma, 1e-6),
            offset_y_sigma=max(fit.offset_y_sigma, 1e-6),
            calibrated=True))
        cal.accel = fit
        cal.stages.append(Stage("accel", ("accel.offset_x", "accel.offset_y"), fit.rms_before_deg,
                                fit.rms_after_deg, None, fit.windows))
    cal.settings = s
    after = rms_errors(segs, [s], reported)[0]
    cal.rms_after = dict(zip(reported, map(float, after)))
    return cal
