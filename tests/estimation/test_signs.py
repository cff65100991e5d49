"""Signs and tracking against simulated physics (acceptance 2 of issue 2).

Two independent physics sources: ``physics.simulate_eq18`` (eq. 18 integrated
here with solve_ivp, pivot at rest) and ``tiltcan.sim`` (the simulator's RK4
rig, with its own sensor models) made noise-free (24-bit encoder, ideal gyro and
accelerometer, no timestamp jitter). Prefilter off: there is no noise to filter.

Tolerances, from the physics of a sigmoid step theta(t) (A = 15-20 deg, width
0.15 s; peak rates below):

* raw pendulum: lags by the damping term, |phi - theta| ~ K |theta_d|
  (K = 0.03 s, |theta_d| up to 33 deg/s: up to 1 deg).
* Algorithm 1 neglects theta_dd, so its error is ~ L |theta_dd| (L = 0.006 s^2,
  |theta_dd| up to 85 deg/s^2: up to ~0.5 deg); tolerance 1.2 L max|theta_dd|.
* Algorithm 2/3 and the model are exact for eq. 18 up to numerics: the
  quadratic fit's truncation (~ w^2 dt^2 |phi_ddd| / 12 in phi_dd), eq. 22's
  delay of w/2 samples in G_d (error L |theta_ddd| w dt / 2), and holding the
  output between samples. For w = 5 at 500 Hz that is a few 0.01 deg;
  tolerance 0.05 deg RMS, 0.15 deg max.
* The paper's printed sign (``phi - asin``) doubles the pendulum's error instead
  of removing it: its error is ~ 2 K |theta_d|, so it must fail the 0.05 deg test
  by far and be worse than the raw pendulum.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from physics import DAMPING, INERTIA, run_bank, simulate_eq18

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.algorithms import DEG, RAD
from tiltcan.estimation.settings import Alg3Settings, DifferentiatorSettings, KalmanSettings, PendulumSettings

SKIP = 0.5  # s of start-up (window fill, Kalman convergence) not scored


def exact_settings(damping: float, inertia: float, lever: float = 0.0, window: int = 5) -> EstimationSettings:
    return EstimationSettings(
        pendulum=PendulumSettings(damping=damping, inertia=inertia, lever=lever),
        differentiator=DifferentiatorSettings(window=window, prefilter_hz=0.0),
        alg3=Alg3Settings(k=damping, l=inertia, m=lever - inertia, n=0.0),
        kalman=KalmanSettings(measurement="model", measurement_noise=0.5, gyro_noise=0.01, bias_walk=0.001),
    )


def rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(e * e)))


def paper_sign_alg2(log, settings: EstimationSettings) -> np.ndarray:
    """Eq. (21) exactly as printed, theta = phi - asin(...), on the bank's own derivatives."""
    from tiltcan.estimation.channels import GyroChannel, PendulumChannel

    pch = PendulumChannel(settings.differentiator, settings.gap_s)
    gch = GyroChannel(settings.differentiator, settings.gap_s)
    events = sorted([(t, 0, v) for t, v in zip(log.pendulum_t, log.pendulum_deg)]
                    + [(t, 1, v) for t, v in zip(log.gyro_t, log.gyro_dps)])
    out_t, out = [], []
    k, l = settings.pendulum.damping, settings.pendulum.inertia
    for t, kind, v in events:
        if kind == 1:
            gch.push(t, v)
            continue
        pch.push(t, v)
        if math.isnan(pch.phi_dd) or math.isnan(gch.g_d):
            continue
        arg = (k * pch.phi_d + l * (pch.phi_dd - gch.g_d)) * DEG
        out_t.append(t)
        out.append(v - math.asin(arg) * RAD)  # the printed sign of eq. (20)/(21)
    return np.asarray(out_t), np.asarray(out)


@pytest.fixture(scope="module")
def eq18_log():
    return simulate_eq18(seconds=3.0, amplitude_deg=15.0, centre_s=1.5, width_s=0.15, gyro_bias_dps=0.0, seed=1)


def test_eq18_signs_and_tracking(eq18_log):
    log = eq18_log
    s = exact_settings(DAMPING, INERTIA)
    t, r = run_bank(EstimatorBank(s), log, every=0.002)
    truth = log.truth_at(t)
    sel = t > SKIP
    err = {n: r[n][sel] - truth[sel] for n in ("pendulum", "alg1", "alg2", "alg3", "model", "kalman")}
    thdd = np.gradient(log.theta_dot_dps, log.t)
    lag = DAMPING * np.max(np.abs(log.theta_dot_dps))
    # the pendulum really lags: the correction has something to correct
    assert np.max(np.abs(err["pendulum"])) > 0.7 * lag
    assert np.max(np.abs(err["alg1"])) < 1.2 * INERTIA * np.max(np.abs(thdd)) + 0.05
    for n in ("alg2", "alg3", "model", "kalman"):
        assert rms(err[n]) < 0.05, (n, rms(err[n]))
        assert np.max(np.abs(err[n])) < 0.15, (n, np.max(np.abs(err[n])))
    # signed check: where the body turns CCW fast, the pendulum lags behind (phi < theta)
    fast = np.interp(t[sel], log.t, log.theta_dot_dps) > 10.0
    assert np.all(err["pendulum"][fast] < 0.0)
    assert np.all(np.abs(err["alg2"][fast]) < 0.2 * np.abs(err["pendulum"][fast]))


def test_paper_printed_sign_fails_the_same_test(eq18_log):
    log = eq18_log
    s = exact_settings(DAMPING, INERTIA)
    t, wrong = paper_sign_alg2(log, s)
    truth = log.truth_at(t)
    sel = t > SKIP
    e_wrong = wrong[sel] - truth[sel]
    e_raw = np.interp(t[sel], log.pendulum_t, log.pendulum_deg) - truth[sel]
    assert rms(e_wrong) > 0.05 * 10  # fails the 0.05 deg tolerance by an order of magnitude
    assert rms(e_wrong) > 1.5 * rms(e_raw)  # worse than not correcting at all (~2x)
    # the corrected sign on the very same derivatives passes
    bank_t, r = run_bank(EstimatorBank(s), log, every=0.002)
    sel2 = bank_t > SKIP
    assert rms(r["alg2"][sel2] - log.truth_at(bank_t)[sel2]) < 0.05


def test_negative_tilt_sign(eq18_log):
    """Mirror the motion: every estimate mirrors (no hidden sign assumptions)."""
    log = simulate_eq18(seconds=3.0, amplitude_deg=-15.0, centre_s=1.5, width_s=0.15, seed=2)
    s = exact_settings(DAMPING, INERTIA)
    t, r = run_bank(EstimatorBank(s), log, every=0.002)
    truth = log.truth_at(t)
    sel = t > SKIP
    assert truth[-1] == pytest.approx(-15.0, abs=0.01)
    for n in ("alg2", "alg3", "model", "kalman"):
        assert rms(r[n][sel] - truth[sel]) < 0.05, n


def _clean_suite():
    from tiltcan.sim.sensors import AccelSpec, EncoderSpec, GyroSpec, SensorSuite, Timing

    def timing(hz: float) -> Timing:
        return Timing(rate_hz=hz, latency_s=0.0, jitter_s=0.0, clock_ppm=0.0)

    return SensorSuite(
        pendulum=EncoderSpec(timing=timing(500.0), bits=24, noise_deg=0.0),
        gyro=GyroSpec(timing=timing(1000.0), bias_dps=0.0, bias_walk_dps_per_sqrt_s=0.0,
                      noise_density_dps_per_sqrt_hz=0.0, g_sensitivity_dps_per_ms2=0.0),
        accel=AccelSpec(timing=timing(1000.0), noise_density_ms2_per_sqrt_hz=0.0, bias_x_ms2=0.0, bias_y_ms2=0.0),
        pot=None,
    )


def test_simulator_noise_free_eq18_rig():
    """tiltcan.sim, noise-free, pivot P2 on the tilt axis (l12 = 0, so a = 0) and no
    Coulomb friction: eq. 18 holds exactly, same tolerances as above."""
    sim = pytest.importorskip("tiltcan.sim")
    rig = sim.Rig().replace(l12=0.0, coulomb=0.0)
    res = sim.simulate("sigmoid", seconds=4.0, vibration="none", seed=0, rig=rig, sensors=_clean_suite())
    p = res.rig.normalised()
    s = exact_settings(p["damping"], p["inertia"])
    t, r = run_bank(EstimatorBank(s), res, every=0.002)
    truth = res.truth_at(t)
    sel = t > 1.0
    thdd = np.max(np.abs(res.theta_ddot))
    assert np.max(np.abs(r["alg1"][sel] - truth[sel])) < 1.2 * p["inertia"] * thdd + 0.05
    for n in ("alg2", "alg3", "model", "kalman"):
        e = r[n][sel] - truth[sel]
        assert rms(e) < 0.05, (n, rms(e))
        assert np.max(np.abs(e)) < 0.15, (n, np.max(np.abs(e)))


def test_simulator_noise_free_default_rig_with_lever():
    """The simulator's default rig has P2 0.2 m above the tilt axis: the pivot's
    tangential acceleration l12 theta_dd swings the pendulum (not in eq. 18).
    Algorithm 2 as printed (lever = 0) then misses (l12/g) theta_dd (~1.7 deg at
    the peak); corrected Algorithm 2 (coefficient L - J, J = l12/g), Algorithm 3
    with M = l12/g - L and the model with lever = l12/g absorb it. Tolerance as
    above plus the Coulomb dead band (coulomb / (m g l_p) = 0.02 deg)."""
    sim = pytest.importorskip("tiltcan.sim")
    res = sim.simulate("sigmoid", seconds=4.0, vibration="none", seed=0, sensors=_clean_suite())
    p = res.rig.normalised()
    lever = res.rig.l12 / res.rig.gravity
    deadband = math.degrees(res.rig.friction_deadband)
    for with_lever in (True, False):
        s = exact_settings(p["damping"], p["inertia"], lever=lever if with_lever else 0.0)
        t, r = run_bank(EstimatorBank(s), res, every=0.002)
        truth = res.truth_at(t)
        sel = t > 1.0
        e2 = r["alg2"][sel] - truth[sel]
        if with_lever:
            for n in ("alg2", "alg3", "model", "kalman"):
                e = r[n][sel] - truth[sel]
                assert rms(e) < 0.05 + deadband, (n, rms(e))
        else:  # eq. 21 as printed: the unmodelled pivot term is visible
            assert np.max(np.abs(e2)) > 0.5 * lever * np.max(np.abs(res.theta_ddot))
