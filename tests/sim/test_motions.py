"""Analytic motion derivatives against central finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.errors import SimulationError
from tiltcan.sim.motions import Chirp, Sigmoid, Sine, Static, Steps, rider_lean

MOTIONS = [Static(7.0), Sigmoid(), Steps(), Sine(10.0, 0.7, 3.0, 0.4), Chirp(5.0, 0.2, 5.0, 10.0),
           rider_lean(20.0, seed=5), Sine(3.0, 1.0) + Sigmoid()]


@pytest.mark.parametrize("motion", MOTIONS, ids=lambda m: type(m).__name__)
def test_derivatives_match_finite_differences(motion) -> None:  # type: ignore[no-untyped-def]
    t = np.linspace(0.0, 15.0, 3001)
    h = 1e-5
    th, w, a = motion(t)
    th_p, w_p, _ = motion(t + h)
    th_m, w_m, _ = motion(t - h)
    scale_w = max(1.0, float(np.max(np.abs(w))))
    scale_a = max(1.0, float(np.max(np.abs(a))))
    assert np.max(np.abs((th_p - th_m) / (2 * h) - w)) < 1e-6 * scale_w
    assert np.max(np.abs((w_p - w_m) / (2 * h) - a)) < 1e-5 * scale_a


def test_sigmoid_reaches_its_levels() -> None:
    th, _, _ = Sigmoid(0.0, 20.0, 2.0, 0.15)(np.array([0.0, 2.0, 8.0]))
    assert np.degrees(th) == pytest.approx([0.0, 10.0, 20.0], abs=1e-3)


def test_rider_lean_peaks_at_40_deg_and_is_seeded() -> None:
    t = np.linspace(0, 60, 6001)
    a, b, c = rider_lean(60, seed=1), rider_lean(60, seed=1), rider_lean(60, seed=2)
    assert np.degrees(np.max(np.abs(a(t)[0]))) == pytest.approx(40.0, abs=0.05)
    assert np.array_equal(a(t)[0], b(t)[0])
    assert not np.array_equal(a(t)[0], c(t)[0])


def test_bad_motion_parameters_raise_named_errors() -> None:
    with pytest.raises(SimulationError, match="width"):
        Sigmoid(width=0.0)
    with pytest.raises(SimulationError, match="peak_deg"):
        rider_lean(10, peak_deg=120)
