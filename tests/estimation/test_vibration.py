"""With vibration (tiltcan.sim, realistic sensors): the paper's ordering, and what we ship.

The simulator's "ride" vibration shakes the body at 45 Hz firing harmonics plus
broadband; the accelerometer sees it directly while the pendulum (natural
frequency ~2 Hz) filters it mechanically. The paper's Figs. 7-8 ordering: the
raw pendulum beats the accelerometer. Our default primary (Kalman filter fed
with the gyro-driven pendulum model) must beat both, and every paper algorithm.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from compare import errors, rig_settings  # noqa: E402

sim = pytest.importorskip("tiltcan.sim")


@pytest.fixture(scope="module")
def ride():
    return sim.simulate("sigmoid-ride", seconds=8.0, seed=0)


def test_pendulum_beats_accelerometer_under_vibration(ride):
    e, _ = errors(ride, rig_settings(ride))
    rms = {n: v[0] for n, v in e.items()}
    assert rms["pendulum"] < rms["accel"] / 5
    assert rms["alg1"] < rms["accel"] / 5


def test_default_primary_beats_every_paper_estimator(ride):
    e, _ = errors(ride, rig_settings(ride))
    rms = {n: v[0] for n, v in e.items()}
    assert rms["kalman"] < 0.1
    for n in ("accel", "pendulum", "alg1", "alg2", "alg3"):
        assert rms["kalman"] < rms[n] / 3, n


def test_dropouts_restart_cleanly():
    """IMU silent 10-12 s, encoder silent 20-21.5 s, 2 % loss: no crash, no nan after
    the inputs return, and the Kalman estimate is back within 0.5 deg within 1 s."""
    res = sim.simulate("faults", seconds=25.0, seed=0)
    from tiltcan.estimation import EstimatorBank

    from physics import run_bank

    bank = EstimatorBank(rig_settings(res))
    t, r = run_bank(bank, res, every=0.01)
    truth = res.truth_at(t)
    assert bank._gch.restarts >= 1 and bank._pch.restarts >= 1
    for lo, hi in ((13.0, 20.0), (22.5, 25.0)):
        sel = (t > lo) & (t < hi)
        k = r["kalman"][sel]
        assert np.all(np.isfinite(k))
        assert np.max(np.abs(k - truth[sel])) < 0.5
    # during the IMU dropout the gyro-based estimates are not computable
    during = (t > 10.2) & (t < 11.9)
    assert np.all(np.isnan(r["alg2"][during]))
    assert np.all(np.isfinite(r["alg1"][during]))
    assert not math.isnan(r["pendulum"][during][-1])


def test_paper_ordering_on_the_sigmoid_step_without_vibration():
    """Issue 3, acceptance 2 (Figs. 5, 9, 11): with calibrated parameters and the
    default (noisy, quantised, jittered) sensors, Algorithm 1 improves on the raw
    pendulum and Algorithm 2 on Algorithm 1 -- the latter only because tiltcan's
    Algorithm 2 carries the pivot term eq. 18 lacks (docs/estimators.md)."""
    res = sim.simulate("sigmoid", seconds=6.0, vibration="none", seed=0)
    e, _ = errors(res, rig_settings(res))
    rms = {n: v[0] for n, v in e.items()}
    assert rms["alg1"] < 0.9 * rms["pendulum"]
    assert rms["alg2"] < 0.8 * rms["alg1"]
