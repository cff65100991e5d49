"""The adaptive estimator's pendulum model against the simulator's physics, and its wiring."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.adaptive import NonlinearPendulum
from tiltcan.estimation.pendulum_model import PendulumModel
from tiltcan.estimation.settings import PendulumSettings
from tiltcan.sim.library import RIGS, Case


def _psi_errors(case: Case) -> tuple[float, float, float]:
    """RMS error (deg) of the nonlinear and linear models fed the true rate and phi."""
    r = case.simulate()
    n = r.rig.normalised()
    p = PendulumSettings(damping=n["damping"], inertia=n["inertia"], lever=r.rig.l12 / r.rig.gravity)
    nm, lm = NonlinearPendulum(p), PendulumModel(p)
    t = r.gyro_sample_t
    thd = np.interp(t, r.t, r.theta_dot_dps)
    phi = np.interp(t, r.t, r.phi_deg)
    out_n, out_l = np.empty(t.size), np.empty(t.size)
    for i in range(t.size):
        nm.step(t[i], thd[i], phi[i], False)
        lm.step(t[i], thd[i], False)
        out_n[i], out_l[i] = nm.psi_deg, lm.psi_deg
    truth = np.interp(t, r.t, r.psi_deg)
    m = t > 1.0
    rms = lambda e: float(np.sqrt(np.mean(e[m] ** 2)))  # noqa: E731
    return rms(out_n - truth), rms(out_l - truth), rms(truth)


@pytest.mark.parametrize("rig", RIGS[:2], ids=lambda r: r.name)
def test_nonlinear_model_follows_the_swing_through_resonance(rig):
    # chirp through resonance, no vibration: the swing reaches tens of degrees, where
    # the linearised model fails; the simulator integrates the full equation independently
    case = Case("chirp", "sweep", "none", rig, 0, 24.0)
    e_nonlinear, e_linear, swing = _psi_errors(case)
    assert swing > 5.0
    assert e_nonlinear < 0.1
    assert e_linear > 3.0 * e_nonlinear


def test_nonlinear_model_equals_the_linear_one_for_small_swings():
    case = Case("sigmoid", "up", "none", RIGS[0], 0, 7.0)
    e_nonlinear, e_linear, _ = _psi_errors(case)
    assert e_nonlinear < 0.05 and abs(e_nonlinear - e_linear) < 0.01


def test_restarts_instead_of_diverging_over_the_top():
    nm = NonlinearPendulum(PendulumSettings(damping=0.02, inertia=0.006, lever=0.02))
    nm.step(0.0, 0.0, 0.0, True)
    for i in range(1, 200):
        nm.step(i * 0.001, 5e4 * math.sin(i), 0.0, False)  # absurd rates
        assert math.isfinite(nm.psi_deg)


def test_bank_offers_adaptive_as_an_estimator_and_a_primary():
    s = dataclasses.replace(EstimationSettings(), primary="adaptive")
    bank = EstimatorBank(s)
    assert math.isnan(bank.estimates().value("adaptive"))
    for k in range(400):
        t = k * 0.001
        bank.on_gyro(t, 0.0)
        if k % 2:
            bank.on_pendulum(t + 0.0002, 5.0)
    # still, pendulum at 5 deg: the estimate is 5 deg (the model's psi is 0 at rest)
    assert abs(bank.estimates().value("adaptive") - 5.0) < 1e-6


def _hold(bank: EstimatorBank, t0: float, seconds: float, angle: float, rate: float) -> float:
    """Feed a still hold at ``angle`` (gyro reading ``rate``: its bias) at 1 kHz; the time after."""
    for k in range(int(seconds * 1000)):
        t = t0 + k * 0.001
        bank.on_gyro(t, rate)
        if k % 2:
            bank.on_pendulum(t + 0.0002, angle)
    return t0 + seconds


def test_a_gap_restarts_the_filter_even_out_of_stillness():
    """Still at 20 deg with a 0.4 deg/s gyro bias, then the inputs stop for 0.5 s and come back
    still at 5 deg with no bias (another log replayed; a re-powered sensor): TiltAngle must not
    carry the still estimate or its confidence across the gap. Before the fix the still exit
    state re-seeded the filter at 20 deg with its small variance (and the bias kept its): 19.6
    deg 1 s later, 10.8 deg after 9 s."""
    bank = EstimatorBank(EstimationSettings())
    t = _hold(bank, 0.0, 20.0, 20.0, 0.4)
    assert bank._adaptive.still.still and abs(bank.estimates().adaptive - 20.0) < 0.01
    t = _hold(bank, t + 0.5, 1.0, 5.0, 0.0)
    assert abs(bank.estimates().adaptive - 5.0) < 0.2
    _hold(bank, t, 5.0, 5.0, 0.0)
    assert abs(bank.estimates().adaptive - 5.0) < 0.01
