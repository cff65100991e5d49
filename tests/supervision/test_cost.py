"""Eq. 29's cost on windows recorded from the simulated rig: where its minimum lies,
what it observes and what it cannot."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tiltcan.calibration.optimize import newton_fd
from tiltcan.sim import simulate
from tiltcan.supervision.cost import alg3_cost, model_cost

from .helpers import record, rig_params

HZ = 5.0
MODEL = ("damping", "inertia", "lever")
ALG3 = ("k", "l", "m", "n")


@pytest.fixture(scope="module")
def chirp():
    """A sweep through the pendulum's ~2 Hz resonance: every model parameter excited."""
    res = simulate("chirp", seconds=30.0, seed=2)
    p = rig_params(res)
    return res, p, record(res, p, 5.0, 25.0)


def _vec(p, names):
    return np.array([p[n] for n in names])


def test_model_fit_from_40_percent_off_finds_the_rig(chirp):
    res, p, w = chirp
    x = _vec(p, MODEL)
    lo, hi = np.array([0.001, 0.0005, 0.0]), np.array([0.5, 0.1, 0.05])
    cost = lambda P: model_cost(w, P, HZ, w.start + 1.5)  # noqa: E731
    r = newton_fd(cost, x * np.array([1.4, 0.6, 1.4]), lo, hi, dp=np.maximum(1e-3 * x, 1e-4 * (hi - lo)), max_iter=30)
    # the rig is nonlinear (sin psi, l12's centripetal term, Coulomb friction): the linear
    # model's best fit lies a few % from the rig's parameters (7 %, 8 %, 3 % measured)
    assert np.all(np.abs(r.x / x - 1.0) < 0.10), r.x / x - 1.0
    assert r.cost < cost(x * np.array([1.4, 0.6, 1.4])) / 2


def test_blind_to_a_constant_angle_offset(chirp):
    _, p, w = chirp
    shifted = dataclasses.replace(w, pendulum={**w.pendulum, "phi": w.pendulum["phi"] + 3.0})
    assert model_cost(shifted, _vec(p, MODEL), HZ) == pytest.approx(model_cost(w, _vec(p, MODEL), HZ), abs=1e-9)
    assert alg3_cost(shifted, _vec(p, ALG3), HZ) == pytest.approx(alg3_cost(w, _vec(p, ALG3), HZ), abs=1e-9)


@pytest.mark.parametrize("bias", [0.5, 2.0])
def test_sees_an_uncorrected_gyro_bias(chirp, bias):
    """A bias b left in G shifts the residual by -b: cost^2 is a parabola in b with
    curvature 1, (F^2(b) + F^2(-b)) / 2 - F^2(0) = b^2 (the Kalman bias must be removed)."""
    _, p, w = chirp

    def with_bias(b):
        return dataclasses.replace(w, pendulum={**w.pendulum, "rate": w.pendulum["rate"] + b},
                                   gyro={**w.gyro, "rate": w.gyro["rate"] + b})

    for f, names in ((model_cost, MODEL), (alg3_cost, ALG3)):
        x = _vec(p, names)
        curvature = (f(with_bias(bias), x, HZ) ** 2 + f(with_bias(-bias), x, HZ) ** 2) / 2 - f(w, x, HZ) ** 2
        assert curvature == pytest.approx(bias**2, rel=0.25), f.__name__


def test_a_batch_is_its_rows(chirp):
    _, p, w = chirp
    rng = np.random.default_rng(4)
    for f, names in ((model_cost, MODEL), (alg3_cost, ALG3)):
        P = _vec(p, names) * rng.uniform(0.7, 1.3, size=(3, len(names)))
        batch = f(w, P, HZ)
        assert batch.shape == (3,)
        assert np.allclose(batch, [f(w, row, HZ) for row in P], rtol=1e-12)


def test_the_rigs_model_parameters_cost_less_than_40_percent_off(chirp):
    """(Algorithm 3's physical K, L, M are not its eq. 29 minimum: its differentiators lag,
    which is what supervising K, L, M, N corrects -- see test_update.py.)"""
    _, p, w = chirp
    x = _vec(p, MODEL)
    for j, name in enumerate(MODEL):
        for factor in (0.6, 1.4):
            off = x.copy()
            off[j] *= factor
            assert model_cost(w, off, HZ) > model_cost(w, x, HZ), (name, factor)


def test_the_model_replay_is_the_live_model_after_the_warm_up():
    """The replay (bilinear filter at the median gyro period, steady-state start) against the
    streaming model the bank ran: 0.004 deg RMS, 0.008 deg max measured after 1.5 s."""
    from tiltcan.estimation import EstimatorBank
    from tiltcan.supervision.cost import model_psi
    from tiltcan.supervision.window import Recorder

    from .helpers import feed, settings_with

    res = simulate("rider-lean", seconds=16.0, seed=1)
    p = rig_params(res)
    bank = EstimatorBank(settings_with(p))
    bank.recorder = Recorder(1e9)
    live = []
    on_pendulum = bank.on_pendulum

    def spy(t, phi):
        on_pendulum(t, phi)
        live.append((t, bank.estimates().model))

    bank.on_pendulum = spy
    feed(bank, res)
    w = bank.recorder.snapshot(5.0, 15.0)
    live = np.array([row for row in live if 5.0 < row[0] <= 15.0])
    assert np.array_equal(live[:, 0], w.pendulum["t"])
    theta = w.pendulum["phi"] + model_psi(w, np.array([_vec(p, MODEL)]))[0]
    after = w.pendulum["t"] > 6.5
    assert np.max(np.abs(theta - live[:, 1])[after]) < 0.02
