"""3-D mounting errors (docs/physics.md M1-M4) against the independent 3-D multibody reference numbers:

* a hinge yawed 2 deg swings the pendulum -0.67 deg while braking at 3 m/s^2;
* a gyro tilted 1 deg adds sin(1 deg) x the yaw rate: 0.33 deg/s in a 19 deg turn;
* pitching 2 deg under braking makes an aligned roll gyro read +0.35 deg/s.
"""

from __future__ import annotations

import math

import numpy as np

from tiltcan.sim import Rig, simulate
from tiltcan.sim.mounting import roll_gyro_rate, steady_hinge_swing_deg
from tiltcan.sim.scenarios import Scenario, _vehicle_sensors
from tiltcan.sim.vehicle import Profile, VehicleMotion, levels

T0 = 8.0  # s, the peak of the braking


def _braking(curvature: float = 0.0) -> VehicleMotion:
    """26 -> 2 m/s on a logistic of width 2 s: 3.0 m/s^2 at T0, its derivative zero there (quasi-static)."""
    return VehicleMotion(Profile(26.0, ((T0, -24.0, 2.0),)), levels(curvature, (), 0.25))


FREE = Rig(coulomb=0.0)  # rig A without its friction dead band (0.02 deg), so it settles on the closed form


def _phi_at_peak(rig: Rig) -> float:
    sc = Scenario("brake", "", lambda sec, seed: _braking(), "none", T0 + 0.5, _vehicle_sensors())
    r = simulate(sc, seed=3, rig=rig)
    return float(np.interp(T0, r.t, r.phi_deg))


def test_a_yawed_hinge_swings_the_pendulum_as_the_closed_form_and_the_multibody_reference():
    assert abs(_braking().speed(np.array([T0]))[1][0] + 3.0) < 1e-12
    assert _phi_at_peak(FREE) == 0.0
    alone = _phi_at_peak(FREE.replace(hinge_yaw_deg=2.0))
    assert abs(alone - steady_hinge_swing_deg(2.0, 3.0)) < 0.01  # -0.612
    dive = _phi_at_peak(FREE.replace(hinge_yaw_deg=2.0, pitch_deg_per_ms2=2.0 / 3.0))  # 2 deg of dive at 3 m/s^2
    assert abs(dive - steady_hinge_swing_deg(2.0, 3.0, 2.0)) < 0.01  # -0.682
    assert abs(dive - (-0.67)) < 0.02 and abs(alone - (-0.67)) < 0.07  # the reference: between the two
    assert abs(_phi_at_peak(FREE.replace(hinge_yaw_deg=-2.0)) + alone) < 1e-3  # odd in the yaw


def test_a_tilted_gyro_reads_sin_tilt_times_the_yaw_gyro():
    turn = Scenario("turn", "", lambda sec, seed: VehicleMotion(levels(10.0, (), 0.3), levels(1 / 30, (), 0.25)),
                    "none", 2.0, _vehicle_sensors())
    plain = simulate(turn, seed=4)
    tilted = simulate(turn, seed=4, rig=Rig(gyro_tilt_deg=1.0))
    extra = tilted.gyro_dps - plain.gyro_dps  # same seed: the same noise and bias
    lean = math.atan(10.0 * 10.0 / 30.0 / 9.80665)  # 18.8 deg
    r = math.degrees(10.0 / 30.0)  # 19.1 deg/s about the world vertical
    np.testing.assert_allclose(extra, math.sin(math.radians(1.0)) * r * math.cos(lean)
                               , atol=1e-9)
    assert abs(extra.mean() / math.cos(lean) - 0.33) < 0.01  # the reference's sin(1 deg) x r
    assert abs(extra.mean() - 0.316) < 0.001  # what the yaw gyro's r cos(theta) carries


def test_pitching_under_braking_makes_an_aligned_roll_gyro_read_r_sin_pitch():
    motion = VehicleMotion(Profile(7.0 + 24.0 * 0.5, ((T0, -24.0, 2.0),)), levels(1 / 40, (), 0.25))
    v, dv, _ = motion.speed(np.array([T0]))
    assert abs(v[0] - 7.0) < 1e-12 and abs(dv[0] + 3.0) < 1e-12
    rig = Rig(pitch_deg_per_ms2=2.0 / 3.0)  # 2 deg nose-down at 3 m/s^2
    t = np.array([T0])
    th, thd, _ = motion(t)
    rate = math.degrees(float(roll_gyro_rate(rig, motion, t, th, thd)[0] - thd[0]))
    assert abs(rate - 0.35) < 0.005  # 7/40 rad/s = 10.03 deg/s x sin(2 deg)
    aligned = math.degrees(float(roll_gyro_rate(Rig(), motion, t, th, thd)[0] - thd[0]))
    assert aligned == 0.0
