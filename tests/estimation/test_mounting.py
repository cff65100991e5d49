"""The input stage for 3-D mounting errors, on closed-form inputs (not tiltcan.sim).

* yaw cross-talk: a gyro reading theta_d + c YawRate + b (c = sin 1 deg, b = 0.6 deg/s) beside a
  pendulum reference of the true tilt plus 0.2 deg of noise, through four 10 s turns at 18 deg/s:
  c identified to 0.02 deg/s of residual at 18 deg/s, and the gyro the estimators see carries
  no more than that of the turn;
* hinge yaw: braking steadily at 3 m/s^2 with hinge_yaw = 2 deg, the pendulum's correction settles
  on the closed form atan(tan(2 deg) 3 / g) = 0.612 deg (what the yawed hinge swings it by).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.mounting import MountingCompensation
from tiltcan.estimation.settings import MountingSettings, PendulumSettings

C_TRUE = math.sin(math.radians(1.0))


def _turns(t: np.ndarray) -> np.ndarray:
    """Yaw rate, deg/s: four 10 s turns of +-18 deg/s with 6 s straights (1 s cosine edges)."""
    yaw = np.zeros_like(t)
    for i, sign in enumerate((1, -1, 1, -1)):
        t0 = 4.0 + 16.0 * i
        edge_in = np.clip(t - t0, 0.0, 1.0)
        edge_out = np.clip(t - t0 - 10.0, 0.0, 1.0)
        yaw += sign * 18.0 * 0.5 * ((1 - np.cos(np.pi * edge_in)) - (1 - np.cos(np.pi * edge_out)))
    return yaw


def test_the_yaw_crosstalk_is_identified_and_removed_to_002_dps():
    rng = np.random.default_rng(24)
    mount = MountingCompensation(MountingSettings(identify_crosstalk=True), PendulumSettings())
    t = np.arange(0.0, 70.0, 0.002)
    yaw = _turns(t)
    theta = 18.0 * np.tanh(yaw / 18.0) + 2.0 * np.sin(0.3 * t)  # leans with the turns, plus a slow rider lean
    theta_d = np.gradient(theta, t)
    gyro = theta_d + C_TRUE * yaw + 0.6 + rng.normal(0.0, 0.1, t.size)
    ref = theta + rng.normal(0.0, 0.2, t.size)
    seen = np.empty(t.size)
    for i in range(t.size):
        mount.on_yaw(t[i], yaw[i])
        mount.pendulum(t[i], ref[i], 0.0)
        seen[i] = mount.gyro(t[i], gyro[i])
    assert abs(mount.crosstalk - C_TRUE) * 18.0 <= 0.02
    last_turn = (t > 53.0) & (t < 62.0)
    residual = (seen - theta_d - 0.6)[last_turn]
    assert abs(residual.mean()) <= 0.02
    assert abs(mount.x[1] - 0.6) < 0.05  # the bias it modelled alongside


def test_without_identification_the_configured_crosstalk_is_removed():
    mount = MountingCompensation(MountingSettings(yaw_crosstalk=0.02, identify_crosstalk=False), PendulumSettings())
    mount.on_yaw(1.0, 15.0)
    assert abs(mount.gyro(1.001, 2.0) - (2.0 - 0.3)) < 1e-12
    assert mount.gyro(1.2, 2.0) == 2.0  # a stale yaw rate (0.1 s): nothing removed


def test_a_yawed_hinge_braking_swing_is_removed_as_the_closed_form():
    mount = MountingCompensation(MountingSettings(hinge_yaw=2.0), PendulumSettings(damping=0.02, inertia=0.006))
    t = np.arange(0.0, 6.0, 0.002)
    speed = 20.0 - 3.0 * t  # braking at 3 m/s^2
    out = []
    for ti, vi in zip(t, speed):
        if round(ti / 0.002) % 10 == 0:  # a 50 Hz wheel speed
            mount.on_speed(ti, vi)
        out.append(mount.pendulum(ti, -0.612, 0.0))  # what the yawed hinge reads (phi, deg)
    expected = math.degrees(math.atan(math.tan(math.radians(2.0)) * 3.0 / 9.80665))
    assert abs(expected - 0.612) < 0.001
    assert abs(out[-1] - (-0.612 + expected)) < 0.002  # corrected back to 0


def test_the_bank_runs_the_stage_only_with_the_vehicle_inputs():
    s = EstimationSettings()
    assert EstimatorBank(s).mounting is None
    bank = EstimatorBank(dataclasses.replace(s, turn=dataclasses.replace(s.turn, enabled=True),
                                             mounting=MountingSettings(yaw_crosstalk=0.05, identify_crosstalk=False)))
    assert bank.mounting is not None
    bank.on_yaw(0.0, 10.0)
    bank.on_gyro(0.001, 1.0)
    assert abs(bank._gch.g - 0.5) < 1e-12  # what every estimator sees: 1 - 0.05 x 10
