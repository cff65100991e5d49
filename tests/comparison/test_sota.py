"""VQF and Fusion checked against hand-computed numbers from their documented behaviour.

Inputs are closed forms (not tiltcan.sim). The expected values come from the libraries'
documentation, worked out by hand here:

* a static accelerometer g (0, sin a, cos a) is a roll of exactly a (both feeds);
* Fusion (gain 0.5 after its 3 s start-up): a complementary filter whose error decays as
  exp(-gain t) after a step of the measured tilt; its Bias (stationary below 3 deg/s for
  3 s, then a 0.02 Hz first-order high-pass) leaves a gyro bias b as the AHRS error
  e(s) = b exp(-A s)/(k - A) + (b/k - b/(k - A)) exp(-k s), s = t - 3, A = 2 pi 0.02, k = 0.5;
* VQF (tauAcc 3 s): the inclination follows a second-order Butterworth low-pass of
  cut-off sqrt(2)/(2 pi tau), so a step leaves exp(-t/tau) (cos(t/tau) + sin(t/tau)) of it;
  its rest detection (restMinT 1.5 s) estimates a constant gyro bias and removes it;
* a constant-rate rotation with a consistent accelerometer is followed exactly, with the right sign.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiltcan.comparison import sota

pytest.importorskip("vqf")
pytest.importorskip("imufusion")

G = 9.80665
FNS = {"vqf": sota.vqf_roll, "fusion": sota.fusion_roll}


def _grid(seconds: float) -> np.ndarray:
    return np.arange(0.0, seconds + 1e-9, 0.001)


def _acc(angle_deg: np.ndarray | float, n: int) -> tuple[np.ndarray, np.ndarray]:
    a = np.radians(np.broadcast_to(angle_deg, (n,)))
    return G * np.sin(a), G * np.cos(a)


@pytest.mark.parametrize("angle", [-33.0, 7.5, 25.0])
def test_a_static_tilt_is_read_exactly_through_both_feeds(angle):
    t = _grid(6.0)

    class R:  # a SimResult-shaped record: the accelerometer and the pendulum agree on the angle
        gyro_t, gyro_dps = t, np.zeros(t.size)
        accel_t = t
        accel_x, accel_y = _acc(angle, t.size)
        pendulum_t, pendulum_deg = t[::2], np.full(t[::2].size, angle)

    out = sota.run_peers(R, np.array([-1.0, 0.0005, 2.0, 5.9]))
    for name, values in out.items():
        assert math.isnan(values[0]), name  # before the first gyro sample: nothing
        assert abs(values[2] - angle) < 2e-3, name  # Fusion's start-up ramp has converged by 2 s
        assert abs(values[3] - angle) < 5e-4, name  # Fusion computes in float32
    assert abs(out["vqf-accel"][1] - angle) < 1e-3  # VQF aligns to the first accelerometer sample


def test_fusion_after_a_step_decays_as_exp_minus_gain_t():
    t = _grid(12.0)
    z = np.where(t >= 5.0, 10.0, 0.0)  # the step comes after the 3 s start-up ramp
    roll = sota.fusion_roll(t, np.zeros(t.size), *_acc(z, t.size))
    for after in (0.5, 1.0, 2.0, 4.0):
        i = int(np.searchsorted(t, 5.0 + after))
        assert abs((10.0 - roll[i]) - 10.0 * math.exp(-0.5 * after)) < 0.01, after


def test_vqf_after_a_step_follows_the_butterworth_response_of_tau_acc_3s():
    t = _grid(12.0)
    z = np.where(t >= 5.0, 10.0, 0.0)
    roll = sota.vqf_roll(t, np.zeros(t.size), *_acc(z, t.size))
    for after in (1.0, 3.0, 6.0):
        u = after / 3.0
        i = int(np.searchsorted(t, 5.0 + after))
        assert abs((10.0 - roll[i]) - 10.0 * math.exp(-u) * (math.cos(u) + math.sin(u))) < 0.03, after


def test_fusion_bias_stage_removes_a_gyro_bias_at_its_documented_rate():
    t = _grid(20.0)
    roll = sota.fusion_roll(t, np.full(t.size, 0.5), *_acc(25.0, t.size))
    s, a, k, b = 17.0, 2 * math.pi * 0.02, 0.5, 0.5
    expected = b * math.exp(-a * s) / (k - a) + (b / k - b / (k - a)) * math.exp(-k * s)  # 0.158 deg
    assert abs((roll[-1] - 25.0) - expected) < 0.003


def test_vqf_estimates_a_gyro_bias_at_rest():
    t = _grid(20.0)
    roll = sota.vqf_roll(t, np.full(t.size, 0.5), *_acc(25.0, t.size))
    assert roll[1000] - 25.0 > 0.1  # 1 s: before rest is detected (restMinT 1.5 s) the bias tilts it
    assert abs(roll[-1] - 25.0) < 0.005  # without the bias estimate it would stay ~0.5 deg/s-worth off


@pytest.mark.parametrize("kind", ["vqf", "fusion"])
@pytest.mark.parametrize("rate", [10.0, -25.0])
def test_a_constant_rate_rotation_is_followed_with_the_right_sign(kind, rate):
    t = _grid(3.0)
    angle = rate * t
    roll = FNS[kind](t, np.full(t.size, rate), *_acc(angle, t.size))
    # within one sample's rotation (Fusion settles one sample ahead: it corrects q(k-1) toward acc(k))
    np.testing.assert_allclose(roll[500:], angle[500:], atol=abs(rate) * 0.001 + 0.002)


def test_the_pendulum_feed_is_g_along_the_pendulum():
    class R:
        accel_t, accel_x, accel_y = np.zeros(1), np.zeros(1), np.zeros(1)
        pendulum_t, pendulum_deg = np.zeros(2), np.array([30.0, -90.0])

    _, ay, az = sota.feeds(R)["pendulum"]
    np.testing.assert_allclose(ay, [G / 2, -G], atol=1e-12)
    np.testing.assert_allclose(az, [G * math.sqrt(3) / 2, 0.0], atol=1e-12)
