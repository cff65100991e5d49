"""The evaluation library: disjoint tune/report seeds, every class present, exact ramp derivatives."""

from __future__ import annotations

import numpy as np

from tiltcan.sim.library import CLASSES, REPORT_SEEDS, RIGS, TUNE_SEEDS, Case, cases


def test_tune_and_report_seeds_are_disjoint_and_every_class_has_every_rig_and_vibration():
    assert not set(TUNE_SEEDS) & set(REPORT_SEEDS)
    cs = list(cases(REPORT_SEEDS))
    for cls in CLASSES:
        mine = [c for c in cs if c.cls == cls]
        assert {c.rig.name for c in mine} == {r.name for r in RIGS}
        assert {c.vibration for c in mine} == {"none", "idle", "ride"}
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
