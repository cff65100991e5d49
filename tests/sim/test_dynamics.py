"""Physics checks of the pendulum model against analytic results (docs/physics.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.special import ellipk

from tiltcan.sim.dynamics import integrate, pendulum_energy
from tiltcan.sim.motions import Motion, Sine, Static
from tiltcan.sim.rig import Rig
from tiltcan.sim.vibration import BaseVibration, GRID_RATE_HZ

NO_VIB = BaseVibration(1.0 / GRID_RATE_HZ, np.zeros(0), np.zeros(0))
FRICTIONLESS = Rig(coulomb=0.0)
IDEAL = Rig(coulomb=0.0, damping=0.0)


def _constant_base(seconds: float, ax: float = 0.0, ay: float = 0.0) -> BaseVibration:
    n = int(seconds * GRID_RATE_HZ) + 10
    return BaseVibration(1.0 / GRID_RATE_HZ, np.full(n, ax), np.full(n, ay))


def _sine_base(seconds: float, freq: float, ax_amp: float) -> BaseVibration:
    n = int(seconds * GRID_RATE_HZ) + 10
    t = np.arange(n) / GRID_RATE_HZ
    return BaseVibration(1.0 / GRID_RATE_HZ, ax_amp * np.sin(2 * math.pi * freq * t), np.zeros(n))


def _crossing_times(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Upward zero crossings, linearly interpolated."""
    idx = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    return t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])


def _steady_amplitude(t: np.ndarray, x: np.ndarray, freq: float, after: float) -> float:
    """Amplitude of the component of x at freq, by projection over whole periods after `after`."""
    periods = int((t[-1] - after) * freq)
    sel = (t >= after) & (t < after + periods / freq)
    ts, xs = t[sel], x[sel] - np.mean(x[sel])
    c = 2 * np.mean(xs * np.cos(2 * math.pi * freq * ts))
    s = 2 * np.mean(xs * np.sin(2 * math.pi * freq * ts))
    return math.hypot(c, s)


def test_static_tilt_settles_at_theta() -> None:
    """Released aligned with the body (phi = 0) at 20 deg tilt, the pendulum settles at phi = theta."""
    theta = math.radians(20.0)
    traj = integrate(FRICTIONLESS, Static(20.0), NO_VIB, 15.0, psi0=theta)
    # decay time constant 1/(zeta w_n) = 0.4 s: after 15 s the residual is e^-37
    assert abs(math.degrees(traj.phi[-1] - theta)) < 1e-6
    assert abs(traj.psi_dot[-1]) < 1e-6


def test_static_tilt_with_coulomb_friction_sticks_inside_deadband() -> None:
    rig = Rig(coulomb=2e-4)  # a sticky bearing: deadband 0.43 deg
    theta = math.radians(20.0)
    traj = integrate(rig, Static(20.0), NO_VIB, 15.0, psi0=theta)
    error = abs(traj.phi[-1] - theta)
    assert error <= rig.friction_deadband * (1 + 1e-9)
    assert traj.psi_dot[-1] == 0.0  # stuck, not creeping
    assert abs(traj.phi[-1] - traj.phi[-2000]) == 0.0  # held still for the last second


def test_energy_conserved_without_damping_or_friction() -> None:
    """60 deg free swing: E = 1/2 I psi_d^2 + m g l_p (1 - cos psi) constant to 1e-8 relative over 20 s.

    RK4 at 0.5 ms with w_n h = 0.0064 has a per-period energy error ~ (w_n h)^4, ~1e-9 here.
    """
    traj = integrate(IDEAL, Static(0.0), NO_VIB, 20.0, psi0=math.radians(60.0))
    energy = pendulum_energy(IDEAL, traj.psi, traj.psi_dot)
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-8


def test_small_angle_frequency_is_sqrt_mglp_over_ip() -> None:
    traj = integrate(IDEAL, Static(0.0), NO_VIB, 20.0, psi0=math.radians(0.5))
    crossings = _crossing_times(traj.t, traj.psi)
    period = float(np.mean(np.diff(crossings)))
    expected = 2 * math.pi / math.sqrt(IDEAL.gravity_torque / IDEAL.inertia)
    # small-angle correction at 0.5 deg is (1 + psi0^2/16) - 1 = 5e-6
    assert period == pytest.approx(expected, rel=2e-5)


def test_large_amplitude_period_matches_elliptic_integral() -> None:
    """The full sin(psi) nonlinearity: T = 4 K(k^2) / w_n with k = sin(psi0 / 2)."""
    psi0 = math.radians(60.0)
    traj = integrate(IDEAL, Static(0.0), NO_VIB, 20.0, psi0=psi0)
    period = float(np.mean(np.diff(_crossing_times(traj.t, traj.psi))))
    expected = 4 * ellipk(math.sin(psi0 / 2) ** 2) / IDEAL.natural_frequency
    assert period == pytest.approx(expected, rel=1e-5)
    assert period > 2 * math.pi / IDEAL.natural_frequency * 1.07  # 7 % longer than small-angle


def test_viscous_decay_rate_and_damped_frequency() -> None:
    rig = FRICTIONLESS
    traj = integrate(rig, Static(0.0), NO_VIB, 6.0, psi0=math.radians(1.0))
    wn, zeta = rig.natural_frequency, rig.damping_ratio
    crossings = _crossing_times(traj.t, traj.psi)
    assert float(np.mean(np.diff(crossings))) == pytest.approx(2 * math.pi / (wn * math.sqrt(1 - zeta**2)), rel=1e-4)
    # exact linear solution with psi(0) = A, psi_d(0) = 0
    wd = wn * math.sqrt(1 - zeta**2)
    t = traj.t
    exact = math.radians(1.0) * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    assert np.max(np.abs(traj.psi - exact)) < math.radians(1.0) * 1e-4  # sin(psi) vs psi at 1 deg: 5e-5


def test_constant_lateral_pivot_acceleration_tilts_pendulum_to_specific_force() -> None:
    """Accelerating P1 at +2 m/s^2 sideways swings the bob back: psi = -atan(a_x / g)."""
    base = _constant_base(15.0, ax=2.0)
    traj = integrate(FRICTIONLESS, Static(0.0), base, 15.0)
    assert traj.psi[-1] == pytest.approx(-math.atan2(2.0, FRICTIONLESS.gravity), abs=1e-8)


def test_vertical_pivot_acceleration_scales_frequency() -> None:
    """Effective gravity g + a_y: w = sqrt(m (g + a_y) l_p / I_p)."""
    base = _constant_base(20.0, ay=4.0)
    traj = integrate(IDEAL, Static(0.0), base, 20.0, psi0=math.radians(0.5))
    period = float(np.mean(np.diff(_crossing_times(traj.t, traj.psi))))
    w = math.sqrt(IDEAL.mass * (IDEAL.gravity + 4.0) * IDEAL.cg_distance / IDEAL.inertia)
    assert period == pytest.approx(2 * math.pi / w, rel=2e-5)


@pytest.mark.parametrize("freq", [12.5, 45.0, 120.0])
def test_lateral_vibration_response_matches_linear_transfer_function(freq: float) -> None:
    """psi amplitude = m l_p A / |m g l_p - I_p w^2 + i C w| for base a_x = A sin(w t)."""
    rig, amp = FRICTIONLESS, 3.0
    base = _sine_base(8.0, freq, amp)
    traj = integrate(rig, Static(0.0), base, 8.0)
    w = 2 * math.pi * freq
    expected = rig.mass * rig.cg_distance * amp / abs(complex(rig.gravity_torque - rig.inertia * w * w, rig.damping * w))
    assert _steady_amplitude(traj.t, traj.psi, freq, after=5.0) == pytest.approx(expected, rel=5e-3)


@pytest.mark.parametrize(("l12", "freq"), [(0.0, 1.0), (0.2, 1.0), (0.2, 2.0), (0.2, 5.0), (0.05, 3.0)])
def test_body_rotation_drives_pendulum_through_l12_and_damping(l12: float, freq: float) -> None:
    """Small sine tilt: psi/theta = (i w C - m l_p l12 w^2) / (m g l_p - I_p w^2 + i w C).

    The numerator's l12 term is the pivot acceleration eq. (18) leaves out; with
    l12 = 0 only the bearing's drag C theta_d moves the pendulum.
    """
    rig = Rig(coulomb=0.0, l12=l12)
    amp_deg = 0.5
    traj = integrate(rig, Sine(amp_deg, freq), NO_VIB, 10.0)
    w = 2 * math.pi * freq
    h = complex(-rig.mass * rig.cg_distance * l12 * w * w, w * rig.damping) / complex(
        rig.gravity_torque - rig.inertia * w * w, w * rig.damping
    )
    expected = math.radians(amp_deg) * abs(h)
    assert _steady_amplitude(traj.t, traj.psi, freq, after=6.0) == pytest.approx(expected, rel=2e-3)


def test_pivot_on_the_body_axis_leaves_the_pendulum_still() -> None:
    """l12 = 0 and C = 0: P2 does not accelerate and no torque reaches the pendulum, psi = 0."""
    rig = Rig(coulomb=0.0, damping=0.0, l12=0.0)
    assert np.max(np.abs(integrate(rig, Sine(20.0, 3.0), NO_VIB, 4.0).psi)) < 1e-12


@dataclass(frozen=True)
class _ConstantAngularAcceleration(Motion):
    alpha: float

    def kinematics(self, t: np.ndarray):  # type: ignore[no-untyped-def]
        return 0.5 * self.alpha * t * t, self.alpha * t, np.full_like(t, self.alpha)


def test_initial_pendulum_acceleration_from_body_angular_acceleration() -> None:
    """At rest, theta_dd = alpha gives psi_dd(0) = m l_p l12 alpha / I_p (a_P2 = -l12 alpha x)."""
    rig = FRICTIONLESS
    traj = integrate(rig, _ConstantAngularAcceleration(2.0), NO_VIB, 0.05)
    expected = rig.mass * rig.cg_distance * rig.l12 * 2.0 / rig.inertia
    assert traj.psi_ddot[0] == pytest.approx(expected, rel=1e-12)
    t = traj.t[20]  # 10 ms: psi = 1/2 psi_dd t^2 to O(t^3)
    assert traj.psi[20] == pytest.approx(0.5 * expected * t * t, rel=0.02)
