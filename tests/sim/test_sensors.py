"""Sensor models: specific force, quantisation, gyro, timing, loss, dropouts, seeding."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tiltcan.errors import SimulationError
from tiltcan.sim import SensorSuite, simulate
from tiltcan.sim.sensors import EncoderSpec, Timing, encoder_reading, schedule, specific_force_body

G = 9.80665


def test_specific_force_at_rest_is_g_sin_and_g_cos() -> None:
    theta = np.radians([-30.0, 0.0, 15.0, 90.0])
    zero = np.zeros_like(theta)
    fx, fy = specific_force_body(theta, zero, zero, zero, zero, 0.1, 0.2, G)
    assert fx == pytest.approx(G * np.sin(theta))
    assert fy == pytest.approx(G * np.cos(theta))


def test_specific_force_rotation_terms() -> None:
    """Upright body, point at (0, r) up: theta_dd pushes it left (-x), theta_d^2 pulls it to P1 (-y)."""
    one, zero = np.ones(1), np.zeros(1)
    fx, fy = specific_force_body(zero, 2.0 * one, 3.0 * one, zero, zero, 0.0, 0.5, G)
    assert fx[0] == pytest.approx(-3.0 * 0.5)
    assert fy[0] == pytest.approx(G - 4.0 * 0.5)


def test_encoder_quantises_to_counts_within_half_an_lsb() -> None:
    spec = EncoderSpec(bits=10)
    phi = np.radians(np.linspace(-170, 170, 5001))
    out = encoder_reading(spec, phi, np.random.default_rng(0))
    lsb = 360 / 1024
    assert np.allclose(out / lsb, np.round(out / lsb))
    assert np.max(np.abs(out - np.degrees(phi))) <= lsb / 2 + 1e-9


def test_schedule_rate_jitter_loss_and_dropout() -> None:
    timing = Timing(rate_hz=500.0, latency_s=0.001, jitter_s=0.0005, loss_prob=0.1, dropouts=((3.0, 4.0),))
    s = schedule(timing, 10.0, np.random.default_rng(1))
    assert np.all(np.diff(s.receive_t) >= 0)
    delay = s.receive_t - s.sample_t
    assert np.all(delay >= 0.001 - 1e-12) and np.all(delay <= 0.0015 + 1e-3)
    assert not np.any((s.sample_t >= 3.0) & (s.sample_t < 4.0))
    sent = s.seq[-1] + 1
    assert sent == pytest.approx(9 * 500, abs=3)  # the dropout second sends nothing
    assert 1 - s.seq.size / sent == pytest.approx(0.1, abs=0.02)
    assert np.all(np.diff(s.seq) >= 1)


def test_gyro_mean_is_rate_plus_bias_on_a_static_rig() -> None:
    r = simulate("static", seconds=5.0, seed=2)
    spec = SensorSuite().gyro
    lateral = G * math.sin(math.radians(15.0))
    expected = spec.bias_dps + spec.g_sensitivity_dps_per_ms2 * lateral
    assert float(np.mean(r.gyro_dps)) == pytest.approx(expected, abs=0.02)


def test_accelerometer_reads_g_sin_g_cos_plus_bias_at_rest() -> None:
    r = simulate("static", seconds=2.0, seed=2)
    spec = SensorSuite().accel
    th = math.radians(15.0)
    assert float(np.mean(r.accel_x)) == pytest.approx(G * math.sin(th) + spec.bias_x_ms2, abs=2e-3)
    assert float(np.mean(r.accel_y)) == pytest.approx(G * math.cos(th) + spec.bias_y_ms2, abs=2e-3)


def test_seeded_and_seed_sensitive() -> None:
    a, b, c = (simulate("sigmoid-ride", seconds=2.0, seed=s) for s in (4, 4, 5))
    assert np.array_equal(a.accel_x, b.accel_x) and np.array_equal(a.pendulum_t, b.pendulum_t)
    assert not np.array_equal(a.accel_x, c.accel_x)


def test_faults_scenario_loses_frames_and_drops_the_imu_out() -> None:
    r = simulate("faults", seconds=15.0, seed=0)
    assert not np.any((r.gyro_sample_t >= 10.0) & (r.gyro_sample_t < 12.0))
    assert np.any(r.gyro_sample_t >= 12.0)  # and it comes back
    assert np.any(np.diff(r.pendulum_seq) > 1)  # losses show as gaps
    assert r.pot_t.size == 0


def test_bad_sensor_settings_are_named() -> None:
    suite = SensorSuite()
    bad = replace(suite, gyro=replace(suite.gyro, timing=Timing(rate_hz=0.0)))
    with pytest.raises(SimulationError, match="gyro: rate_hz"):
        simulate("sigmoid", seconds=1.0, sensors=bad)
