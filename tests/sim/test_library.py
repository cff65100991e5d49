"""The evaluation library: disjoint tune/report seeds, every class present, exact ramp derivatives."""

from __future__ import annotations

import numpy as np

import math

import pytest

from tiltcan.errors import SimulationError
from tiltcan.sim.library import (CLASSES, REPORT_SEEDS, RIGS, TUNE_SEEDS, WIDE_RIGS, WIDENED, Case, case_by_name,
                                 cases, scored_from)


def test_tune_and_report_seeds_are_disjoint_and_every_class_has_every_rig_and_vibration():
    assert not set(TUNE_SEEDS) & set(REPORT_SEEDS)
    cs = list(cases(REPORT_SEEDS))
    for cls in CLASSES:
        mine = [c for c in cs if c.cls == cls]
        rigs = WIDE_RIGS if cls in WIDENED else RIGS
        assert {c.rig.name for c in mine} == {r.name for r in rigs}
        assert {c.vibration for c in mine} >= ({"ride"} if cls == "aggressive" else {"none", "idle", "ride"})
    assert {c.vibration for c in cs if c.cls == "hold"} == {"none", "idle", "ride", "harsh"}
    assert len({r.rig.natural_frequency_hz for r in WIDE_RIGS}) == 5
    assert len({c.name for c in cs}) == len(cs)
    assert len({r.encoder_bits for r in RIGS}) == 3
    assert len({r.rig.coulomb for r in RIGS}) == 3


def test_motions_differ_by_seed_and_have_consistent_derivatives():
    for cls in ("ramp", "sigmoid", "staircase", "chirp", "rider"):
        variant = CLASSES[cls][0][0]
        a = Case(cls, variant, "none", RIGS[0], 2, CLASSES[cls][1]).motion()
        b = Case(cls, variant, "none", RIGS[0], 3, CLASSES[cls][1]).motion()
        t = np.linspace(0.5, 9.5, 20001)
        th, w, acc = a(t)
        assert not np.allclose(th, b(t)[0])
        h = t[1] - t[0]
        np.testing.assert_allclose(np.gradient(th, h)[1:-1], w[1:-1], atol=2e-4 * max(1.0, np.abs(w).max()))
        np.testing.assert_allclose(np.gradient(w, h)[1:-1], acc[1:-1], atol=2e-3 * max(1.0, np.abs(acc).max()))


def test_sigmoid_variants_have_both_signs():
    up = Case("sigmoid", "up", "none", RIGS[0], 2, 7.0).motion()
    down = Case("sigmoid", "down", "none", RIGS[0], 2, 7.0).motion()
    assert up([6.9])[0][0] > up([0.0])[0][0] and down([6.9])[0][0] < down([0.0])[0][0]


def test_widened_cases_draw_their_own_gyro_within_2_dps_and_both_signs():
    cs = [c for c in cases(REPORT_SEEDS + TUNE_SEEDS) if c.cls in WIDENED]
    biases = [c.gyro.bias_dps for c in cs]
    assert max(map(abs, biases)) <= 2.0 and min(biases) < -1.5 and max(biases) > 1.5
    assert len(set(biases)) == len(cs)  # one per case
    assert {c.gyro.bias_dps for c in cases(REPORT_SEEDS, ("static",))} == {0.4}  # the old classes unchanged


def test_a_hold_starts_with_the_pendulum_along_the_body_swings_and_is_scored_from_1s():
    case = case_by_name("hold/8s@7.5/none/A/s2")
    assert scored_from(case) == 1.0
    r = case.simulate()
    early = r.pendulum_sample_t < 0.01
    assert np.all(np.abs(r.pendulum_deg[early]) < 0.5)  # phi ~ 0 at release, not 7.5
    swing = np.abs(r.phi_deg - 7.5)
    assert swing[r.t < 1.0].max() > 5.0  # it swings in the first second ...
    assert swing[r.t > 3.0].max() < 0.1  # ... and has settled by 3 s (A: zeta 0.19)


def test_harsh_vibration_makes_the_accelerometer_read_tens_of_degrees_rms():
    r = case_by_name("hold/8s@7.5/harsh/A/s2").simulate()
    err = np.degrees(np.arctan2(r.accel_x, r.accel_y)) - 7.5
    assert 25.0 < math.sqrt(float(np.mean(err**2))) < 50.0


@pytest.mark.parametrize("rig", ["A", "E"])
def test_aggressive_rides_lean_past_30_deg_at_up_to_150_dps(rig):
    for seed in REPORT_SEEDS:
        th, w, _ = case_by_name(f"aggressive/a/ride/{rig}/s{seed}").motion()(np.linspace(0, 60, 60001))
        th, w = np.degrees(th), np.degrees(w)
        assert th.min() < -30.0 and th.max() > 19.0 and th.min() > -39.0 and th.max() < 29.0
        assert 125.0 < np.abs(w).max() < 165.0


def test_case_by_name_round_trips_and_names_what_is_wrong():
    for c in list(cases((2,)))[::17]:
        assert case_by_name(c.name) == c
    for bad, word in (("hold/8s@7.5/harsh/Z/s2", "'Z'"), ("hold/9s@1/none/A/s2", "'9s@1'"),
                      ("static/hold1s@-12/harsh/A/s2", "'harsh'"), ("hold/8s@7.5/none/A", "CLASS/VARIANT")):
        with pytest.raises(SimulationError, match=word):
            case_by_name(bad)
