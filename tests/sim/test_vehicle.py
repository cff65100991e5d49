"""The vehicle physics against an independent integration and first-principles kinematics.

The reference knows nothing of docs/physics.md's (V1)-(V4): a vehicle drives a circle in
3-D world coordinates, the body's axes are built from its heading and lean, the pendulum
is a point mass on a hinge along the body's forward axis, and its equation is Newton's law
along the swing's tangent, with every acceleration obtained by finite differences of
world positions. Sensors are checked the same way: the body's angular velocity from
R^T dR/dt, the specific force from the second difference of the IMU's position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tiltcan.sim import Rig, simulate
from tiltcan.sim.dynamics import integrate
from tiltcan.sim.motions import Motion
from tiltcan.sim.scenarios import SCENARIOS, get_scenario
from tiltcan.sim.sensors import AccelSpec, GyroSpec, SensorSuite, SpeedSpec, YawSpec, speed_reading
from tiltcan.sim.vibration import generate, parse_vibration

G = 9.80665
V, RADIUS = 10.0, 30.0
OMEGA = V / RADIUS  # the circle is driven counter-clockwise seen from above: a left turn


@dataclass(frozen=True)
class CircleWobble(Motion):
    """Constant speed on a circle, lean = coordinated + a wobble (both exact)."""

    amp: float = math.radians(6.0)
    freq: float = 1.3  # Hz

    def plane(self, t):
        t = np.asarray(t, dtype=float)
        return np.full_like(t, V), np.full_like(t, OMEGA)

    def kinematics(self, t):
        w = 2 * math.pi * self.freq
        base = math.atan(V * OMEGA / G)
        return base + self.amp * np.sin(w * t), self.amp * w * np.cos(w * t), -self.amp * w * w * np.sin(w * t)


def frame(t: float, theta: float):
    """World vectors (P1, e_l, e_z, e_f, x_b, y_b). e_l (the roll plane's x) points out of the
    circle: a positive lean leans toward -e_l, the centre, as a left turn needs."""
    c, s = math.cos(OMEGA * t), math.sin(OMEGA * t)
    p1 = RADIUS * np.array([c, s, 0.0])
    e_l = np.array([c, s, 0.0])
    e_z = np.array([0.0, 0.0, 1.0])
    e_f = np.array([-s, c, 0.0])
    x_b = math.cos(theta) * e_l + math.sin(theta) * e_z
    y_b = math.cos(theta) * e_z - math.sin(theta) * e_l
    return p1, e_l, e_z, e_f, x_b, y_b


def reference_psi(rig: Rig, motion: CircleWobble, seconds: float, psi0: float):
    """Point mass on a hinge along e_f at P2 = P1 + l12 y_b, Newton along the tangent."""
    lp, h = rig.cg_distance, 1e-3  # central differences: truncation ~1e-5 m/s^2, roundoff ~1e-8

    def bob(t: float, psi: float) -> np.ndarray:
        theta = float(motion(t)[0])
        p1, e_l, e_z, _, _, y_b = frame(t, theta)
        return p1 + rig.l12 * y_b + lp * (math.sin(psi) * e_l - math.cos(psi) * e_z)

    def rhs(t, y):
        psi, w = y
        theta_d = float(motion(t)[1])
        d2t = (bob(t + h, psi) - 2 * bob(t, psi) + bob(t - h, psi)) / h**2
        dtp = (bob(t + h, psi + h) - bob(t + h, psi - h) - bob(t - h, psi + h) + bob(t - h, psi - h)) / (4 * h * h)
        _, e_l, e_z, _, _, _ = frame(t, 0.0)
        e_t = math.cos(psi) * e_l + math.sin(psi) * e_z  # d(bob)/d(psi) / l_p
        gvec = np.array([0.0, 0.0, -G])
        torque = -rig.damping * (w - theta_d)
        acc = (e_t @ (gvec - d2t - 2 * dtp * w)) / lp + torque / (rig.mass * lp * lp)
        return [w, acc]

    sol = solve_ivp(rhs, (0.0, seconds), [psi0, 0.0], method="DOP853", rtol=1e-9, atol=1e-10, dense_output=True)
    return sol


@pytest.fixture(scope="module")
def point_rig() -> Rig:
    return Rig(inertia=0.06 * 0.045**2, coulomb=0.0)  # a point mass: I_p = m l_p^2


def test_pendulum_in_a_turn_matches_an_independent_3d_integration(point_rig):
    motion = CircleWobble()
    seconds = 3.0
    psi0 = math.atan(V * OMEGA / G)
    traj = integrate(point_rig, motion, generate(parse_vibration("none"), seconds, np.random.default_rng(0)),
                     seconds, psi0=psi0)
    ref = reference_psi(point_rig, motion, seconds, psi0)
    t = np.linspace(0.0, seconds - 0.01, 400)
    err = np.degrees(traj.psi_at(t) - ref.sol(t)[0])
    swing = np.degrees(np.ptp(ref.sol(t)[0] - motion(t)[0]))
    assert swing > 1.0  # the wobble swings the pendulum relative to the body
    assert np.max(np.abs(err)) < 2e-3, np.max(np.abs(err))


def test_dropping_the_turn_terms_fails_the_same_comparison(point_rig):
    """The comparison can fail: the rig model without the vehicle's terms is off by degrees."""

    @dataclass(frozen=True)
    class NoPath(CircleWobble):
        plane = None  # type: ignore[assignment]

    seconds, psi0 = 2.0, math.atan(V * OMEGA / G)
    traj = integrate(point_rig, NoPath(), generate(parse_vibration("none"), seconds, np.random.default_rng(0)),
                     seconds, psi0=psi0)
    ref = reference_psi(point_rig, CircleWobble(), seconds, psi0)
    t = np.linspace(0.5, seconds - 0.01, 100)
    assert np.max(np.abs(np.degrees(traj.psi_at(t) - ref.sol(t)[0]))) > 5.0


def _ideal_suite() -> SensorSuite:
    return SensorSuite(
        gyro=GyroSpec(bias_dps=0.0, bias_walk_dps_per_sqrt_s=0.0, noise_density_dps_per_sqrt_hz=0.0,
                      g_sensitivity_dps_per_ms2=0.0),
        accel=AccelSpec(noise_density_ms2_per_sqrt_hz=0.0, bias_x_ms2=0.0, bias_y_ms2=0.0),
        pot=None, speed=SpeedSpec(resolution_mps=1e-6), yaw=YawSpec(bias_dps=0.0, bias_walk_dps_per_sqrt_s=0.0,
                                                                   noise_density_dps_per_sqrt_hz=0.0))


def test_sensors_on_a_leaned_turning_body_from_first_principles(monkeypatch):
    """Yaw gyro = omega . y_b (r cos(theta)), roll gyro = omega . e_f, accelerometer = body
    components of (d2 position / dt2 - g): all from rotation matrices and positions."""
    import tiltcan.sim.scenarios as scenarios

    rig = Rig()
    monkeypatch.setitem(scenarios.SCENARIOS, "circle", replace(get_scenario("turn"), name="circle",
                                                               motion=lambda s, seed: CircleWobble()))
    res = simulate("circle", seconds=3.0, vibration="none", rig=rig, sensors=_ideal_suite())
    motion, h = CircleWobble(), 1e-4

    def rot(t):  # right-handed body axes: lateral, up, and x_b x y_b = -e_f (backwards)
        _, _, _, e_f, x_b, y_b = frame(t, float(motion(t)[0]))
        return np.column_stack([x_b, y_b, -e_f])

    def imu(t):
        p1, _, _, _, x_b, y_b = frame(t, float(motion(t)[0]))
        return p1 + rig.accel_lever_x * x_b + rig.accel_lever_y * y_b

    for k in (50, 120, 250):
        t = float(res.yaw_sample_t[k])
        R = rot(t)
        skew = R.T @ (rot(t + h) - rot(t - h)) / (2 * h)  # body-frame angular velocity, skew form
        omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])  # about (x_b, y_b, -e_f)
        assert res.yaw_dps[k] == pytest.approx(math.degrees(omega[1]), abs=1e-5)
        th = float(motion(t)[0])
        assert math.degrees(omega[1]) == pytest.approx(math.degrees(OMEGA * math.cos(th)), abs=1e-5)
    for k in (300, 1200, 2500):
        t = float(res.gyro_sample_t[k])
        R = rot(t)
        skew = R.T @ (rot(t + h) - rot(t - h)) / (2 * h)
        # the roll plane's CCW sense is a rotation about e_l x e_z = -e_f
        assert res.gyro_dps[k] == pytest.approx(math.degrees(skew[1, 0]), abs=1e-4)
        t = float(res.accel_sample_t[k])
        f_world = (imu(t + h) - 2 * imu(t) + imu(t - h)) / h**2 - np.array([0.0, 0.0, -G])
        f_body = rot(t).T @ f_world
        assert res.accel_x[k] == pytest.approx(f_body[0], abs=2e-4)
        assert res.accel_y[k] == pytest.approx(f_body[1], abs=2e-4)


def test_coordinated_turn_pendulum_reads_the_apparent_vertical_hang_off_reads_the_offset():
    for name, offset in (("turn", 0.0), ("turn-hang-off", -6.0)):
        res = simulate(name, vibration="none", seed=1)
        steady = (res.t > 9.0) & (res.t < 13.0)
        lean = res.theta_deg[steady].mean()
        assert lean == pytest.approx(math.degrees(math.atan(100 / 30 / G)) + offset, abs=0.01)
        # the pendulum hangs along the specific force: relative to the body it shows the
        # lean against the apparent vertical (the rider's offset), not the lean; within the
        # friction dead band (0.022 deg) and the bob's own centrifugal shift (0.009 deg)
        assert res.phi_deg[steady].mean() == pytest.approx(lean - res.apparent_vertical_deg[steady].mean(), abs=0.035)
        assert abs(res.phi_deg[steady].mean() - offset) < 0.1


def test_wheel_speed_is_the_period_mean_quantised_and_zero_below_its_floor():
    spec = SpeedSpec()
    grid = np.linspace(0.0, 2.0, 4001)
    v = 3.0 * grid  # 3 m/s^2 from rest
    t = np.array([0.1, 0.5, 1.0, 1.5])
    got = speed_reading(spec, t, grid, v)
    mean = 3.0 * (t - 0.01)  # the mean over the last 20 ms lags by 10 ms
    expect = np.where(mean < spec.min_mps, 0.0, np.round(mean * 36) / 36)
    assert np.allclose(got, expect)
    slip = speed_reading(replace(spec, scale=1.3), t[-1:], grid, v)
    assert slip[0] == pytest.approx(1.3 * mean[-1], abs=1 / 72)


def test_vehicle_scenarios_send_speed_and_yaw_and_rigs_do_not():
    for name in ("turn", "s-bend", "roundabout", "turn-braking"):
        assert SCENARIOS[name].sensors.speed is not None and SCENARIOS[name].sensors.yaw is not None
    res = simulate("s-bend", seconds=4.0, seed=0)
    assert 45 <= res.speed_t.size / 4.0 <= 51 and 95 <= res.yaw_t.size / 4.0 <= 101
    assert simulate("sigmoid", seconds=1.0).speed_t.size == 0
