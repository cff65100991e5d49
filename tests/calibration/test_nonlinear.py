"""The pendulum refinement on adaptive's nonlinear model (tiltcan.calibration.nonlinear),
checked against closed forms: a constant gyro bias, and the model's steady swing at a
constant body rate (eq. 18: sin psi = K theta_dot with no lever)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiltcan.calibration import nonlinear
from tiltcan.calibration.data import Segment
from tiltcan.estimation.settings import EstimationSettings, PendulumSettings

EMPTY = np.zeros(0)


def _segment(pot_t, pot, pendulum_t, pendulum, gyro_t, gyro) -> Segment:
    return Segment("synthetic", "0" * 64, np.asarray(pendulum_t, float), np.asarray(pendulum, float),
                   np.asarray(gyro_t, float), np.asarray(gyro, float), EMPTY, EMPTY, EMPTY,
                   np.asarray(pot_t, float), np.asarray(pot, float))


def test_reference_bias_is_the_rate_the_potentiometer_did_not_move() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 10.0, 0.001)
    pot_t = np.arange(0.0, 10.0, 0.01)
    angle = lambda x: 10.0 * np.sin(2 * np.pi * 0.5 * x) + 3.0 * x  # noqa: E731  deg
    rate = 10.0 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t) + 3.0
    gyro = rate + 0.37 + rng.normal(0.0, 0.05, t.size)
    seg = _segment(pot_t, angle(pot_t), EMPTY, EMPTY, t, gyro)
    assert nonlinear.reference_bias(seg, seg.gyro_t, seg.gyro) == pytest.approx(0.37, abs=2e-3)


@pytest.mark.parametrize("bias", [0.0, 0.8])
def test_measurement_is_the_potentiometer_at_the_steady_swing(bias: float) -> None:
    """Body turning at 30 deg/s: the pendulum trails by psi = asin(K theta_dot) (L psi_dd = 0, no
    lever); phi + psi must give the body angle back, bias removed, at every pot sample."""
    k, u = 0.05, 30.0  # s, deg/s
    psi = math.degrees(math.asin(k * math.radians(u)))
    pot_t = np.arange(0.0, 5.0, 0.01)
    gyro_t = np.arange(0.0, 5.0, 0.001)
    seg = _segment(pot_t, u * pot_t, pot_t, u * pot_t - psi, gyro_t, np.full(gyro_t.size, u + bias))
    d = nonlinear.drive(seg, EstimationSettings())
    theta = nonlinear.measurement(d, PendulumSettings(damping=k, inertia=0.01, lever=0.0))
    assert np.max(np.abs(theta - seg.pot)) < 1e-9
    # and the error eq. 23 scores grows with a wrong damping (sin psi = K u no longer holds)
    far = nonlinear.rms_errors([seg], [d], [PendulumSettings(damping=k, inertia=0.01, lever=0.0),
                                             PendulumSettings(damping=1.2 * k, inertia=0.01, lever=0.0)])
    assert far[0] < 1e-9 and far[1] == pytest.approx(abs(math.degrees(math.asin(1.2 * k * math.radians(u))) - psi),
                                                     rel=1e-6)


def test_the_mounting_offset_is_subtracted_as_from_every_output() -> None:
    """An encoder mounted 2 deg off, with ``estimation.mount_offset = 2`` (what ``calibrate
    --zero`` writes): eq. 23 is what it is with the encoder mounted true (no lever, so the
    model does not see phi's offset)."""
    k, u, off = 0.05, 30.0, 2.0
    psi = math.degrees(math.asin(k * math.radians(u)))
    pot_t = np.arange(0.0, 5.0, 0.01)
    gyro_t = np.arange(0.0, 5.0, 0.001)
    pend = [PendulumSettings(damping=k, inertia=0.01, lever=0.0), PendulumSettings(damping=1.2 * k, inertia=0.01,
                                                                                    lever=0.0)]
    true = _segment(pot_t, u * pot_t, pot_t, u * pot_t - psi, gyro_t, np.full(gyro_t.size, u))
    shifted = _segment(pot_t, u * pot_t, pot_t, u * pot_t - psi + off, gyro_t, np.full(gyro_t.size, u))
    want = nonlinear.rms_errors([true], [nonlinear.drive(true, EstimationSettings())], pend)
    d = nonlinear.drive(shifted, EstimationSettings())
    assert nonlinear.rms_errors([shifted], [d], pend, mount_offset=off) == pytest.approx(want, abs=1e-9)
    assert nonlinear.rms_errors([shifted], [d], pend)[0] == pytest.approx(off, rel=1e-6)  # not subtracted: off
