"""Unit tests against known maths: differentiators, prefilter, asin clip, eq. 1, Kalman, model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from tiltcan.estimation.algorithms import accel_tilt, alg1, alg2, alg3, clipped_asin
from tiltcan.estimation.differentiator import LocalQuadratic, Prefilter, WindowSlope
from tiltcan.estimation.kalman import FilterpyEngine, FloatEngine, TiltKalman
from tiltcan.estimation.pendulum_model import PendulumModel
from tiltcan.estimation.settings import KalmanSettings, PendulumSettings


def jittered(n: int, dt: float, seed: int, start: float = 10.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return start + np.cumsum(rng.uniform(0.4 * dt, 1.6 * dt, n))


@pytest.mark.parametrize("window", [3, 5, 8, 16, 64])
def test_local_quadratic_is_exact_on_a_quadratic_with_jitter(window):
    a, b, c = 2.0, -3.0, 40.0
    t = jittered(500, 0.002, seed=window)
    d = LocalQuadratic(window)
    for k, tk in enumerate(t):
        d.push(tk, a + b * tk + c * tk * tk)
        if k >= window:
            slope, curv = d.derivatives()
            assert slope == pytest.approx(b + 2 * c * tk, rel=1e-6, abs=1e-6)
            assert curv == pytest.approx(2 * c, rel=1e-6)


def test_local_quadratic_matches_polyfit_on_noisy_data():
    rng = np.random.default_rng(3)
    t = jittered(300, 0.001, seed=4)
    y = np.sin(7 * t) + rng.normal(0, 0.01, t.size)
    w = 12
    d = LocalQuadratic(w)
    for k in range(t.size):
        d.push(t[k], y[k])
        if k >= w:
            tt, yy = t[k - w + 1:k + 1], y[k - w + 1:k + 1]
            c2, c1, _ = np.polyfit(tt - tt[-1], yy, 2)
            slope, curv = d.derivatives()
            assert slope == pytest.approx(c1, rel=1e-6, abs=1e-8)
            assert curv == pytest.approx(2 * c2, rel=1e-6, abs=1e-6)


def test_local_quadratic_not_ready_until_full_and_after_reset():
    d = LocalQuadratic(5)
    for k in range(4):
        d.push(k * 0.01, 1.0)
        assert not d.ready
    d.push(0.04, 1.0)
    assert d.ready
    d.reset()
    assert not d.ready


def test_window_slope_is_eq22_with_real_timestamps():
    t = jittered(200, 0.001, seed=5)
    w = 8
    s = WindowSlope(w)
    for k, tk in enumerate(t):
        g = 5.0 + 3.0 * tk
        out = s.push(tk, g)
        if k < w:
            assert math.isnan(out)
        else:
            assert out == pytest.approx(3.0, rel=1e-9)
    # and on a curve it is the secant over the last w intervals
    s = WindowSlope(4)
    for tk in t[:10]:
        out = s.push(tk, tk * tk)
    assert out == pytest.approx((t[9] ** 2 - t[5] ** 2) / (t[9] - t[5]))


@pytest.mark.parametrize("order", [1, 2, 3])
def test_prefilter_dc_gain_and_ramp_delay(order):
    hz = 10.0
    tau = 1 / (2 * math.pi * hz)
    f = Prefilter(hz, order)
    t = jittered(5000, 0.001, seed=order)
    for tk in t:
        y = f.step(tk, 2.0 * tk)
    # a ramp comes out delayed by order * tau, exactly (first-order hold), whatever the jitter
    assert y == pytest.approx(2.0 * (t[-1] - order * tau), abs=1e-6)
    assert f.delay_s == pytest.approx(order * tau)
    f.reset()
    assert f.step(99.0, 7.0) == 7.0  # restarts at rest on the new value


def test_prefilter_off_is_identity():
    f = Prefilter(0.0, 2)
    assert f.step(0.0, 3.0) == 3.0 and f.step(0.1, -4.0) == -4.0


def test_clipped_asin_flags():
    assert clipped_asin(0.5) == (math.asin(0.5), False)
    assert clipped_asin(1.5) == (math.pi / 2, True)
    assert clipped_asin(-2.0) == (-math.pi / 2, True)
    v, flag = clipped_asin(math.nan)
    assert math.isnan(v) and not flag
    _, flag = alg1(0.0, 1e6, 0.0, 0.02, 0.006)
    assert flag


def test_accel_tilt_eq1_all_quadrants():
    g = 9.8
    for th in (-170.0, -90.0, -30.0, 0.0, 30.0, 120.0):
        r = math.radians(th)
        assert accel_tilt(g * math.sin(r), g * math.cos(r)) == pytest.approx(th)


def test_algorithms_closed_form():
    """theta = phi + asin(...) with rates converted to rad/s inside asin."""
    k, l = 0.03, 0.006
    phi, pd, pdd, gd = 4.0, 20.0, -50.0, 30.0
    th1, _ = alg1(phi, pd, pdd, k, l)
    assert th1 == pytest.approx(phi + math.degrees(math.asin(math.radians(k * pd + l * pdd))))
    th2, _ = alg2(phi, pd, pdd, gd, k, l)
    assert th2 == pytest.approx(phi + math.degrees(math.asin(math.radians(k * pd + l * (pdd - gd)))))
    th3, _ = alg3(phi, pd, pdd, gd, 10.0, k, l, -l, 0.002)
    assert th3 == pytest.approx(th2 + 0.002 * 10.0)


def test_kalman_converges_to_a_constant_bias():
    """At a constant tilt with a gyro reading only its bias, b -> bias and theta -> tilt."""
    kf = TiltKalman(KalmanSettings(measurement="pendulum", measurement_noise=0.5, gyro_noise=0.05, bias_walk=0.002))
    rng = np.random.default_rng(0)
    bias, tilt = 0.7, -4.0
    t = 0.0
    for k in range(20000):  # 20 s at 1 kHz, measurement at 500 Hz
        t += 0.001 * rng.uniform(0.7, 1.3)
        kf.on_gyro(t, bias + rng.normal(0, 0.05), gap=k == 0)
        if k % 2:
            kf.on_measurement(t + 0.0002, tilt + rng.normal(0, 0.5))
    assert kf.bias == pytest.approx(bias, abs=0.05)
    assert kf.angle == pytest.approx(tilt, abs=0.1)


@pytest.mark.parametrize("engine", ["floats", "filterpy"])
def test_kalman_batched_predict_equals_per_sample_filterpy(engine):
    """Predicting once per measurement over the integrated gyro = filterpy predicting at every gyro sample."""
    s = KalmanSettings(measurement="pendulum", measurement_noise=0.3, gyro_noise=0.1, bias_walk=0.01, update_hz=0.0,
                       engine=engine)
    ours = TiltKalman(s)
    ref = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    ref.H = np.array([[1.0, 0.0]])
    ref.R = np.array([[s.measurement_noise**2]])
    qg, qb = s.gyro_noise**2, s.bias_walk**2
    rng = np.random.default_rng(1)
    t, g_prev = 0.0, None
    ours.on_gyro(t, 1.0, gap=True)
    g_prev = 1.0
    started = False
    for k in range(1, 3000):
        dt = 0.001 * rng.uniform(0.5, 1.5)
        t += dt
        g = 1.0 + math.sin(3 * t) + rng.normal(0, 0.1)
        ours.on_gyro(t, g, gap=False)
        if started:
            ref.F = np.array([[1.0, -dt], [0.0, 1.0]])
            ref.B = np.array([[dt], [0.0]])
            ref.Q = np.array([[qg * dt + qb * dt**3 / 3, -qb * dt**2 / 2], [-qb * dt**2 / 2, qb * dt]])
            ref.predict(u=np.array([[0.5 * (g_prev + g)]]))
        g_prev = g
        if k % 3 == 0:  # measurement exactly at the gyro time
            z = 2.0 + rng.normal(0, 0.3)
            ours.on_measurement(t, z)
            if not started:
                ref.x = np.array([[z], [0.0]])
                ref.P = np.array([[s.measurement_noise**2, 0.0], [0.0, s.initial_bias**2]])
                started = True
            else:
                ref.update(np.array([[z]]))
    ours._flush()
    assert float(ours.x[0, 0]) == pytest.approx(float(ref.x[0, 0]), abs=1e-9)
    assert float(ours.x[1, 0]) == pytest.approx(float(ref.x[1, 0]), abs=1e-9)
    np.testing.assert_allclose(ours.P, ref.P, rtol=1e-6, atol=1e-12)


def test_kalman_engines_agree_through_gaps_the_rate_cap_and_an_engine_switch():
    """The float engine and filterpy's KalmanFilter follow the same x and P step for step."""
    rng = np.random.default_rng(7)
    base = KalmanSettings(measurement="pendulum", measurement_noise=0.4, gyro_noise=0.08, bias_walk=0.005, update_hz=50.0)
    a = TiltKalman(base)
    b = TiltKalman(dataclasses.replace(base, engine="filterpy"))
    assert isinstance(a.engine, FloatEngine) and isinstance(b.engine, FilterpyEngine)
    t = 0.0
    for k in range(6000):
        t += 0.001 * rng.uniform(0.6, 1.4)
        if k in (2000, 4000):
            t += 0.3  # a gyro outage: the angle's uncertainty is inflated on return
        g = 3.0 * math.cos(t) + 0.6 + rng.normal(0, 0.08)  # theta = 3 sin t, bias 0.6
        for f in (a, b):
            f.on_gyro(t, g, gap=k in (0, 2000, 4000))
        if k % 2:
            z = 3.0 * math.sin(t + 0.0003) + rng.normal(0, 0.4)
            for f in (a, b):
                f.on_measurement(t + 0.0003, z)
        if k % 500 == 499:
            np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-9)
            np.testing.assert_allclose(a.P, b.P, rtol=1e-9, atol=1e-15)
            assert a.angle == pytest.approx(b.angle, abs=1e-9)
    assert a.bias == pytest.approx(0.6, abs=0.1)  # and it did converge
    # switching engines on reload keeps the state
    x, P = a.x.copy(), a.P.copy()
    a.configure(dataclasses.replace(base, engine="filterpy"))
    assert isinstance(a.engine, FilterpyEngine)
    np.testing.assert_array_equal(a.x, x)
    np.testing.assert_array_equal(a.P, P)
    with pytest.raises(ValueError, match="unknown Kalman engine 'numba'"):
        a.configure(dataclasses.replace(base, engine="numba"))


def test_pendulum_model_step_response_matches_the_ode():
    """Body rate ramping 0 -> u over the first sample interval (the model's input is linear
    between samples), then constant: psi -> K u through the damped second-order transient."""
    from scipy.integrate import solve_ivp

    k, l = 0.03, 0.006
    m = PendulumModel(PendulumSettings(damping=k, inertia=l, lever=0.0))
    rng = np.random.default_rng(2)
    times = np.cumsum(0.001 * rng.uniform(0.5, 1.5, 4000))
    t1 = times[0]
    u = math.radians(20.0)

    def rhs(t, y):
        return [y[1], (u * min(t / t1, 1.0) - y[0] - k * y[1]) / l]

    sol = solve_ivp(rhs, (0, times[-1]), [0.0, 0.0], rtol=1e-10, atol=1e-13, dense_output=True, max_step=t1)
    m.step(0.0, 0.0, restart=True)
    worst = 0.0
    for t in times:
        m.step(t, 20.0, restart=False)
        worst = max(worst, abs(m.psi_deg - math.degrees(k * sol.sol(t)[0])))
    assert worst < 2e-3 * math.degrees(k * u)  # trapezoid at ~1 ms: 0.2 % of the final value
    assert m.psi_deg == pytest.approx(math.degrees(k * u), rel=1e-3)
