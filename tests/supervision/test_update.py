"""The guard and the fit of one update (tiltcan.supervision.update) on a simulated ride."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tiltcan.config import Settings
from tiltcan.sim import simulate
from tiltcan.supervision.cost import alg3_theta
from tiltcan.supervision.update import Job, compute

from .helpers import record, rig_params

OFF = {"k": 1.4, "l": 0.6, "m": 1.4, "n": 1.0, "damping": 1.4, "inertia": 0.6, "lever": 1.4}
SETTINGS = Settings().supervision


@pytest.fixture(scope="module")
def ride():
    res = simulate("rider-lean", seconds=30.0, seed=5)
    truth = rig_params(res)
    off = {k: v * OFF[k] for k, v in truth.items()}
    return res, truth, off, record(res, off, 0.0, 30.0)


def _window(w, start, end):
    p = w.pendulum
    g = w.gyro
    ps = (p["t"] > start) & (p["t"] <= end)
    gs = (g["t"] > start) & (g["t"] <= end)
    return dataclasses.replace(w, start=start, end=end, pendulum={k: v[ps] for k, v in p.items()},
                               gyro={k: v[gs] for k, v in g.items()})


def test_a_fit_is_applied_only_after_fresh_data_confirms_it(ride):
    res, truth, off, w = ride
    first = compute(Job(_window(w, 2.0, 12.0), -np.inf, off, {}, SETTINGS))
    assert first.params == off  # nothing to confirm yet: the set in use is unchanged
    assert set(first.candidates) == {"alg3", "model"}
    second = compute(Job(_window(w, 7.0, 17.0), 12.0, off, first.candidates, SETTINGS))
    assert second.groups["model"].verdict == "accepted"
    assert second.groups["alg3"].verdict == "accepted"
    # the accepted model is nearer the rig's damping and lever than the 40 % off start
    for name in ("damping", "lever"):
        assert abs(second.params[name] / truth[name] - 1.0) < 0.2, name


def test_the_accepted_alg3_set_has_a_lower_angle_error_on_later_data(ride):
    """The guard judges by eq. 29 alone; the truth (the rig's tilt) shows it was right."""
    res, truth, off, w = ride
    first = compute(Job(_window(w, 2.0, 12.0), -np.inf, off, {}, SETTINGS))
    second = compute(Job(_window(w, 7.0, 17.0), 12.0, off, first.candidates, SETTINGS))
    later = _window(w, 17.0, 30.0)
    reference = res.truth_at(later.pendulum["t"])

    def rms(params):
        theta = alg3_theta(later, np.array([[params[n] for n in "klmn"]]))[0]
        return float(np.sqrt(np.mean((theta - reference) ** 2)))

    assert rms(second.params) < 0.7 * rms(off)


def test_a_candidate_outside_the_bounds_is_rejected(ride):
    _, truth, off, w = ride
    wild = {"alg3": {"k": 0.9, "l": off["l"], "m": off["m"], "n": off["n"]}}  # k_max is 0.5
    out = compute(Job(_window(w, 7.0, 17.0), 12.0, off, wild, SETTINGS))
    assert out.groups["alg3"].verdict == "rejected: out of bounds"
    assert out.params["k"] == off["k"]


def test_a_candidate_raising_the_fresh_cost_is_rejected(ride):
    _, truth, off, w = ride
    worse = {"model": {"damping": off["damping"] * 2.0, "inertia": off["inertia"], "lever": 0.0}}
    out = compute(Job(_window(w, 7.0, 17.0), 12.0, off, worse, SETTINGS))
    assert out.groups["model"].verdict.startswith("rejected: fresh cost")
    assert {k: out.params[k] for k in ("damping", "inertia", "lever")} == {
        k: off[k] for k in ("damping", "inertia", "lever")}


def test_a_still_body_is_not_fitted():
    res = simulate("static", seconds=10.0, seed=1)
    truth = rig_params(res)
    w = record(res, truth, 4.0, 10.0)  # after the pendulum has settled
    out = compute(Job(w, -np.inf, truth, {}, SETTINGS))
    assert out.candidates == {}
    assert all(g.fit.startswith("not fitted") for g in out.groups.values())
