"""The physics statements of docs/physics.md about the paper, with exact (truth) derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.sim import Rig, simulate


def _rms_deg(x: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(x**2))))


def _inversions(rig: Rig, scenario: str) -> tuple[dict[str, float], float]:
    """RMS errors of raw phi and of eq. (20)/(21) fed with exact derivatives; and the accelerometer's."""
    result = simulate(scenario, rig=rig, seed=3)
    tr = result.trajectory
    norm = rig.normalised()
    phi_d = tr.theta_dot - tr.psi_dot
    phi_dd = tr.theta_ddot - tr.psi_ddot
    inside = norm["damping"] * phi_d + norm["inertia"] * phi_dd
    estimates = {
        "raw": tr.phi,
        "alg1": tr.phi + np.arcsin(np.clip(inside, -1, 1)),
        "alg2": tr.phi + np.arcsin(np.clip(inside - norm["inertia"] * tr.theta_ddot, -1, 1)),
        "alg2_corrected": tr.phi
        + np.arcsin(np.clip(norm["damping"] * phi_d + norm["inertia"] * phi_dd
                            - rig.theta_ddot_coefficient() * tr.theta_ddot, -1, 1)),
    }
    errors = {k: _rms_deg(v - tr.theta) for k, v in estimates.items()}
    accel = np.arctan2(result.accel_x, result.accel_y)
    truth = np.interp(result.accel_sample_t, tr.t, tr.theta)
    return errors, _rms_deg(accel - truth)


def test_eq18_is_exact_when_the_pendulum_pivot_is_on_the_body_axis() -> None:
    errors, _ = _inversions(Rig(coulomb=0.0, l12=0.0, accel_lever_y=0.0), "sigmoid")
    assert errors["alg2"] < 1e-3  # deg: eq. (21) with exact theta_dd inverts (S3) when l12 = 0
    assert errors["alg1"] < errors["raw"]


def test_with_l12_the_paper_coefficient_of_theta_ddot_is_wrong() -> None:
    errors, _ = _inversions(Rig(coulomb=0.0), "sigmoid")  # default l12 = 0.2 m > I_p/(m l_p)
    assert errors["alg1"] < errors["raw"]
    assert errors["alg2"] > errors["alg1"]  # the paper's eq. (21) is worse than eq. (20) here
    assert errors["alg2_corrected"] < 0.05 * errors["alg1"]  # (I_p - m l_p l12) fixes it


def test_under_ride_vibration_the_raw_pendulum_beats_the_accelerometer() -> None:
    errors, accel = _inversions(Rig(), "sigmoid-ride")
    assert errors["raw"] < accel / 10


def test_exact_inversion_of_the_pendulum_brings_the_vibration_back() -> None:
    """Infinite-bandwidth Algorithm 1 recovers the specific-force direction: accelerometer-like error."""
    errors, accel = _inversions(Rig(), "sigmoid-ride")
    assert errors["alg1"] > 10 * errors["raw"]
    assert errors["alg1"] == pytest.approx(accel, rel=0.4)
