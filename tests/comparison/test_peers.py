"""The peers are checked against known numbers, so a broken peer cannot flatter tiltcan.

Inputs are built here from closed forms (not from tiltcan.sim): a static accelerometer
g (sin a, cos a) must give atan2 exactly; a gyro of constant rate must be integrated
exactly; every filter must converge to a known static attitude from a wrong start and
follow a known constant-rate rotation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiltcan.comparison import peers

G = 9.80665


def _static(angle_deg: float, seconds: float = 20.0, bias: float = 0.0):
    t = np.arange(0.0, seconds, 0.001)
    a = math.radians(angle_deg)
    return t, np.full(t.size, bias), np.full(t.size, angle_deg), G * math.sin(a), G * math.cos(a)


@pytest.mark.parametrize("angle", [-37.0, -3.2, 0.0, 12.5, 60.0])
def test_static_accelerometer_gives_atan2_exactly(angle):
    t, _, _, ax, ay = _static(angle, 1.0)

    class R:  # a SimResult-shaped record
        gyro_t, gyro_dps = t, np.zeros(t.size)
        accel_t, accel_x, accel_y = t, np.full(t.size, ax), np.full(t.size, ay)
        pendulum_t, pendulum_deg = t, np.full(t.size, angle)

    out = peers.run_peers(R, t[100::10], names=("kf-accel", "comp-accel"))
    expected = math.degrees(math.atan2(ax, ay))
    assert abs(expected - angle) < 1e-12
    for name in ("kf-accel", "comp-accel"):
        np.testing.assert_allclose(out[name], expected, atol=1e-9)


@pytest.mark.parametrize("kind", ["madgwick", "mahony"])
@pytest.mark.parametrize("angle", [-25.0, 40.0])
def test_ahrs_converges_to_the_known_attitude_from_a_wrong_start(kind, angle):
    # ahrs returns q unchanged when the gyro reads exactly 0 (no accelerometer correction
    # either), so a gyro that never reads 0 -- as no real one does
    t, g, _, _, _ = _static(angle, 20.0, bias=1e-9)
    z = np.full(t.size, angle)
    z_start = z.copy()
    z_start[0] = angle - 20.0  # the start quaternion is taken from the first sample
    roll = peers.ahrs_filter(kind, t, g, np.where(np.arange(t.size) == 0, z_start, z))
    assert abs(roll[0] - (angle - 20.0)) < 1e-9  # it did start wrong
    assert abs(roll[-1] - angle) < 0.05  # ... and converged (ahrs' default gains)


@pytest.mark.parametrize("kind", ["madgwick", "mahony"])
def test_ahrs_follows_a_constant_rate_rotation_with_the_right_sign(kind):
    t = np.arange(0.0, 4.0, 0.001)
    rate = 10.0  # deg/s, tilt = 10 t
    angle = rate * t
    roll = peers.ahrs_filter(kind, t, np.full(t.size, rate), angle)
    np.testing.assert_allclose(roll[-1], angle[-1], atol=0.2)


def test_classic_kf_integrates_the_gyro_exactly_without_measurements():
    t = np.arange(0.0, 2.0, 0.001)
    out = peers.classic_kf(t, np.full(t.size, 3.0), np.full(t.size, 1.0), np.zeros(t.size, dtype=bool))
    np.testing.assert_allclose(out[-1], 1.0 + 3.0 * t[-1], atol=1e-9)


def test_classic_kf_learns_the_gyro_bias_and_holds_the_angle():
    t, _, z, _, _ = _static(7.5, 60.0)
    out = peers.classic_kf(t, np.full(t.size, 0.4), z, np.ones(t.size, dtype=bool))
    assert abs(out[-1] - 7.5) < 1e-3  # bias 0.4 deg/s absorbed into the bias state


def test_complementary_filter_settles_with_the_known_time_constant():
    t = np.arange(0.0, 5.0, 0.001)
    out = peers.complementary(t, np.zeros(t.size), np.full(t.size, 10.0), tau=0.5)
    out[0] = 10.0
    # from 10 deg held by z it stays; from a step of z it follows 1 - exp(-t / tau)
    step = peers.complementary(t, np.zeros(t.size), np.where(t > 0, 10.0, 0.0), tau=0.5)
    i = int(np.searchsorted(t, 0.5))
    assert abs(step[i] - 10.0 * (1 - math.exp(-1.0))) < 0.05
    np.testing.assert_allclose(out, 10.0, atol=1e-9)


def test_peers_are_read_at_the_newest_gyro_sample_before_each_output_time():
    t = np.arange(0.0, 1.0, 0.001)

    class R:
        gyro_t, gyro_dps = t, np.full(t.size, 2.0)
        accel_t, accel_x, accel_y = t, np.zeros(t.size), np.full(t.size, G)
        pendulum_t, pendulum_deg = t[::2], np.zeros(t[::2].size)

    out = peers.run_peers(R, np.array([-0.5, 0.5005]), names=("kf-pend",))
    assert math.isnan(out["kf-pend"][0])
    held, new = peers.measurement_at(t, R.pendulum_t, R.pendulum_deg)
    assert new[2] and not new[1] and held.size == t.size
