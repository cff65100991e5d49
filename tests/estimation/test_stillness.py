"""``adaptive``'s still fusion (issue 10) against the simulator's truth.

The accelerometer's offsets come from a separate calibration log (``calibration-holds``,
its own seed), fitted by :func:`tiltcan.calibration.accel.fit_accel`, never from the truth.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from tiltcan.calibration.accel import fit_accel
from tiltcan.calibration.data import Segment
from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.settings import AccelSettings, PendulumSettings
from tiltcan.sim.library import RIGS, Case
from tiltcan.sim.motions import Motion, Sigmoid
from tiltcan.sim.scenarios import Scenario, get_scenario
from tiltcan.sim.sensors import SensorSuite
from tiltcan.sim.simulator import simulate


def _segment(r) -> Segment:
    return Segment("cal", "", r.pendulum_t, r.pendulum_deg, r.gyro_t, r.gyro_dps, r.accel_t, r.accel_x,
                   r.accel_y, r.pot_t, r.pot_deg)


@functools.lru_cache(maxsize=None)  # a 160 s simulation per rig; AccelSettings is frozen
def _calibrated(rig, bits: int, seed: int = 900) -> AccelSettings:
    spec = get_scenario("calibration-holds")
    sensors = dataclasses.replace(spec.sensors, pendulum=dataclasses.replace(spec.sensors.pendulum, bits=bits))
    fit = fit_accel([_segment(simulate(spec, seed=seed, rig=rig, sensors=sensors))])
    return AccelSettings(offset_x=fit.offset_x, offset_y=fit.offset_y, offset_x_sigma=fit.offset_x_sigma,
                         offset_y_sigma=fit.offset_y_sigma, calibrated=True)


def _settings(r, bits: int, accel: AccelSettings, still: bool = True) -> EstimationSettings:
    n = r.rig.normalised()
    base = EstimationSettings()
    return dataclasses.replace(
        base, primary="adaptive", accel=accel,
        pendulum=PendulumSettings(damping=n["damping"], inertia=n["inertia"], lever=r.rig.l12 / r.rig.gravity),
        still=dataclasses.replace(base.still, enabled=still, pendulum_floor=360.0 / 2**bits / math.sqrt(12.0)))


def _replay(settings: EstimationSettings, r) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, adaptive, pendulum, still flag) after every gyro sample."""
    bank = EstimatorBank(settings)
    ev = sorted([(t, 0, v, 0.0) for t, v in zip(r.pendulum_t, r.pendulum_deg)]
                + [(t, 1, v, 0.0) for t, v in zip(r.gyro_t, r.gyro_dps)]
                + [(t, 2, x, y) for t, x, y in zip(r.accel_t, r.accel_x, r.accel_y)])
    ts, ad, pe, st = [], [], [], []
    for t, k, x, y in ev:
        if k == 0:
            bank.on_pendulum(t, x)
        elif k == 2:
            bank.on_accel(t, x, y)
        else:
            bank.on_gyro(t, x)
            e = bank.estimates()
            ts.append(t)
            ad.append(e.adaptive)
            pe.append(e.pendulum)
            st.append(bank._adaptive.still.still)
    return np.array(ts), np.array(ad), np.array(pe), np.array(st)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e * e)))


@pytest.mark.parametrize("rig,vibration", [(RIGS[0], "none"), (RIGS[1], "ride")], ids=["A-none", "B-ride"])
def test_a_still_hold_beats_the_quantised_pendulum_and_the_filter(rig, vibration) -> None:
    case = Case("static", "hold10s@7.5", vibration, rig, 7, 14.0)
    r = case.simulate()
    t, ad, pe, _ = _replay(_settings(r, rig.encoder_bits, _calibrated(rig.rig, rig.encoder_bits)), r)
    _, kf, _, _ = _replay(_settings(r, rig.encoder_bits, AccelSettings(), still=False), r)
    truth = r.truth_at(t)
    m = t > 4.0
    err, pend, before = _rms(ad[m] - truth[m]), _rms(pe[m] - truth[m]), _rms(kf[m] - truth[m])
    # rig A 12-bit: the encoder alone is 0.03 deg off (a count is 0.088 deg); the filter without
    # still fusion 0.01-0.04 deg; in ride the pendulum swings 0.1 deg
    assert err < 0.006, (err, pend, before)
    assert err < 0.3 * pend and err < 0.5 * before, (err, pend, before)


def test_without_a_calibration_the_accelerometer_is_not_used() -> None:
    rig = RIGS[0]
    r = Case("static", "hold10s@7.5", "none", rig, 7, 14.0).simulate()
    a = _replay(_settings(r, 12, AccelSettings(offset_x=0.03, calibrated=False)), r)[1]
    b = _replay(_settings(r, 12, AccelSettings(offset_x=-0.5, offset_y=0.4, calibrated=False)), r)[1]
    np.testing.assert_array_equal(a, b)
    c = _replay(_settings(r, 12, AccelSettings(offset_x=-0.5, offset_y=0.4, calibrated=True)), r)[1]
    assert not np.array_equal(a, c)


def _run_motion(motion: Motion, seconds: float, rig_index: int = 0, vibration: str = "none", seed: int = 8):
    rig = RIGS[rig_index]
    base = SensorSuite()
    sensors = dataclasses.replace(base, pendulum=dataclasses.replace(base.pendulum, bits=rig.encoder_bits), pot=None)
    spec = Scenario("t", "t", lambda sec, s: motion, vibration, seconds, sensors)
    r = simulate(spec, seed=seed, rig=rig.rig)
    acc = _calibrated(rig.rig, rig.encoder_bits)
    return r, _replay(_settings(r, rig.encoder_bits, acc), r), _replay(_settings(r, rig.encoder_bits, acc, False), r)


def test_motion_ends_stillness_at_once_and_is_followed() -> None:
    # 5 s still, then a 15 deg step (width 0.1 s): the gyro ends stillness within a few ms and
    # the output follows the step as well as the filter alone does, give or take the still
    # estimate's own error at the exit (~0.005 deg after 3 s) and the creep of the sigmoid's
    # tail the gyro lets through before it ends stillness (up to angle_tol = 0.01 deg)
    r, (t, ad, _, still), (_, kf, _, _) = _run_motion(Sigmoid(0.0, 15.0, 5.5, 0.1), 9.0)
    truth = r.truth_at(t)
    rate = np.interp(t, r.t, r.theta_dot_dps)
    assert still[(t > 4.0) & (t < 4.5)].all()  # still before the step
    onset = t[np.argmax(np.abs(rate) > 1.0)]
    ended = t[(t > 4.5) & ~still][0]
    assert ended < onset + 0.01, (onset, ended)
    w = (t > 5.0) & (t < 6.5)
    assert np.max(np.abs(ad[w] - truth[w])) < np.max(np.abs(kf[w] - truth[w])) + 0.02


def test_a_drift_slower_than_the_rate_tolerance_is_followed() -> None:
    # 0.05 deg/s (half the rate tolerance) from 5 s: the gyro cannot tell it from its bias, the
    # pendulum (16-bit) sees it: stillness must end and the estimate follow the 1 deg drift
    class Drift(Motion):
        def kinematics(self, t):  # type: ignore[override]
            w = np.where(t > 5.0, math.radians(0.05), 0.0)
            return np.radians(3.0) + w * np.maximum(t - 5.0, 0.0), w, np.zeros_like(t)

    r, (t, ad, _, _), _ = _run_motion(Drift(), 25.0, rig_index=2)
    truth = r.truth_at(t)
    late = t > 10.0
    assert np.max(np.abs(ad[late] - truth[late])) < 0.05


def test_a_still_output_does_not_carry_the_gyros_random_walk() -> None:
    # rig C (16-bit, a count 0.0055 deg), no vibration: the encoder's cell alone is 0.0018 deg
    # off at 7.5 deg. While still the true rate is 0, so the gyro's turn within a 0.1 s block
    # is noise (n^2 tau / 2: ~0.0008 deg RMS); the still output changes only when a block
    # closes (at most 10 distinct values a second), and its error stays below the cell's
    rig = RIGS[2]
    r = Case("static", "hold10s@7.5", "none", rig, 7, 14.0).simulate()
    t, ad, pe, still = _replay(_settings(r, rig.encoder_bits, _calibrated(rig.rig, rig.encoder_bits)), r)
    truth = r.truth_at(t)
    m = (t > 4.0) & still
    assert m.sum() > 0.9 * (t > 4.0).sum()
    seconds = t[m][-1] - t[m][0]
    changes = int(np.count_nonzero(np.diff(ad[m])))
    assert changes <= 10.0 * seconds + 2, (changes, seconds)
    assert _rms(ad[m] - truth[m]) < _rms(pe[m] - truth[m]), (_rms(ad[m] - truth[m]), _rms(pe[m] - truth[m]))
