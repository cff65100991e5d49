"""The EstimatorBank's contract: names, nan before data, bad input ignored, flags, reload."""

import dataclasses
import math

import pytest

from tiltcan.estimation import ESTIMATORS, REQUIRES, EstimationSettings, Estimates, EstimatorBank, requires
from tiltcan.estimation.settings import KalmanSettings, MEASUREMENTS, OutputFilterSettings


def feed_rest(bank: EstimatorBank, t0: float, t1: float, tilt_deg: float = 3.0, bias: float = 0.0, dt: float = 0.001):
    g = 9.80665
    ax, ay = g * math.sin(math.radians(tilt_deg)), g * math.cos(math.radians(tilt_deg))
    n = int(round((t1 - t0) / dt))
    for i in range(n):
        t = t0 + i * dt
        bank.on_gyro(t, bias)
        bank.on_pendulum(t + 0.0003, tilt_deg)
        bank.on_accel(t + 0.0006, ax, ay)


def test_nan_before_any_input():
    est = EstimatorBank(EstimationSettings()).estimates()
    assert isinstance(est, Estimates)
    for name in ESTIMATORS:
        assert math.isnan(est.value(name))
    assert math.isnan(est.rate) and math.isnan(est.gyro_bias) and math.isnan(est.supervision_cost)
    assert est.supervision_updates == 0
    s = EstimationSettings().alg3
    assert (est.k, est.l, est.m, est.n) == (s.k, s.l, s.m, s.n)


def test_value_rejects_unknown_name():
    with pytest.raises(KeyError):
        Estimates().value("nope")


def test_at_rest_every_estimator_reads_the_tilt():
    # adaptive as the primary: the bank runs it only then (every other estimator always)
    bank = EstimatorBank(dataclasses.replace(EstimationSettings(), primary="adaptive"))
    feed_rest(bank, 0.0, 2.0, tilt_deg=3.0)
    est = bank.estimates()
    for name in ESTIMATORS:
        assert est.value(name) == pytest.approx(3.0, abs=1e-6), name


def test_bad_and_out_of_order_samples_are_ignored():
    bank = EstimatorBank(dataclasses.replace(EstimationSettings(), primary="adaptive"))
    feed_rest(bank, 0.0, 0.5, tilt_deg=3.0)
    before = bank.estimates()
    bank.on_pendulum(0.1, 50.0)  # in the past
    bank.on_pendulum(0.4993, 50.0)  # the last pendulum time again (a new one would move the estimates)
    bank.on_gyro(0.2, 100.0)
    bank.on_accel(0.3, 9.8, 0.0)
    for bad in (math.nan, math.inf, -math.inf):
        bank.on_pendulum(bad, 50.0)
        bank.on_gyro(bad, 50.0)
        bank.on_accel(bad, 1.0, 1.0)
        bank.on_pendulum(0.6, bad)
        bank.on_gyro(0.6, bad)
        bank.on_accel(0.6, bad, 1.0)
        bank.on_accel(0.6, 1.0, bad)
    after = bank.estimates()
    for name in ESTIMATORS:
        assert after.value(name) == pytest.approx(before.value(name), abs=1e-9), name
    feed_rest(bank, 0.6, 0.8, tilt_deg=3.0)  # still alive afterwards
    assert bank.estimates().kalman == pytest.approx(3.0, abs=1e-3)


def test_asin_flag_is_set_by_clipping_and_cleared_by_reading():
    bank = EstimatorBank(EstimationSettings())
    feed_rest(bank, 0.0, 0.1)
    assert bank.take_asin_saturated() is False
    # a pendulum jumping 40 deg in 1 ms: K phi_d alone is 0.02 s * 700 rad/s >> 1
    t = 0.1
    for i in range(10):
        bank.on_pendulum(t + i * 0.001, 3.0 + 40.0 * (i % 2))
    assert bank.take_asin_saturated() is True
    assert bank.take_asin_saturated() is False


def test_requires():
    assert REQUIRES["accel"] == {"accel"}
    assert REQUIRES["pendulum"] == {"pendulum"}
    assert REQUIRES["alg1"] == {"pendulum"}
    assert REQUIRES["alg2"] == REQUIRES["alg3"] == {"pendulum", "gyro"}
    for m in MEASUREMENTS:
        s = dataclasses.replace(EstimationSettings(), kalman=KalmanSettings(measurement=m))
        need = requires("kalman", s)
        assert "gyro" in need
        assert requires(m, s) <= need
    accel = dataclasses.replace(EstimationSettings(), kalman=KalmanSettings(measurement="accel"))
    assert requires("kalman", accel) == {"gyro", "accel"}
    with pytest.raises(KeyError):
        requires("nope")


def test_reload_keeps_kalman_state_and_swaps_parameters():
    bank = EstimatorBank(EstimationSettings())
    feed_rest(bank, 0.0, 3.0, tilt_deg=3.0, bias=0.5)
    before = bank.estimates()
    b0, k0 = before.gyro_bias, before.kalman
    assert k0 == pytest.approx(3.0, abs=0.01)  # converged at rest
    new = dataclasses.replace(
        EstimationSettings(),
        kalman=KalmanSettings(measurement="pendulum", measurement_noise=1.0),
    )
    new = dataclasses.replace(new, alg3=dataclasses.replace(new.alg3, k=0.03, n=0.001))
    bank.reload(new)
    est = bank.estimates()
    assert est.gyro_bias == pytest.approx(b0)
    assert est.kalman == pytest.approx(k0, abs=1e-12)  # the state survived the reload
    assert (est.k, est.n) == (0.03, 0.001)
    bank.set_alg3_params(0.1, 0.2, 0.3, 0.4)
    est = bank.estimates()
    assert (est.k, est.l, est.m, est.n) == (0.1, 0.2, 0.3, 0.4)


def test_output_filter_streams_and_delays():
    """The FIR passes DC with unit gain and delays a step by about (taps-1)/2 grid samples."""
    of = OutputFilterSettings(enabled=True, taps=51, cutoff_hz=20.0, rate_hz=1000.0)
    bank = EstimatorBank(dataclasses.replace(EstimationSettings(), output_filter=of))
    feed_rest(bank, 0.0, 0.5, tilt_deg=1.0)
    assert bank.estimates().pendulum == pytest.approx(1.0, abs=1e-9)
    # a step of the pendulum from 1 to 2 deg at t = 0.5: half way after 25 ms
    crossing = None
    for i in range(100):
        t = 0.5 + i * 0.001
        bank.on_pendulum(t, 2.0)
        bank.on_gyro(t + 0.0001, 0.0)
        if crossing is None and bank.estimates().pendulum >= 1.5:
            crossing = t - 0.5
    assert crossing is not None
    assert 0.023 <= crossing <= 0.028
