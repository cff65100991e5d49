"""``adaptive``'s batch twin (estimation/batch/adaptive.py; its hot loop compiled,
_adaptive_kernel.pyx) against the streaming estimator: bit-identical values, read sparsely (the hot path keeps its state in
locals between reads, so a dense read would hide a value it forgot to carry) and densely.

The reference is the streaming object itself (``fast=False``: ``AdaptiveTilt.on_gyro`` /
``on_pendulum`` / ``on_accel`` per sample) and the whole :class:`EstimatorBank` fed by
time; every case below passes through the hot path's hand-overs to the streaming methods
(a gap, the filter's updates, blocks ending, stillness starting and ending)."""

from __future__ import annotations

import dataclasses
import functools
import os

import numpy as np
import pytest

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.adaptive import AdaptiveTilt
from tiltcan.estimation.batch import BatchBank, BatchInputs
from tiltcan.estimation.batch import adaptive as batch_adaptive
from tiltcan.estimation.batch.adaptive import adaptive_angles
from tiltcan.estimation.settings import AccelSettings, PendulumSettings
from tiltcan.sim import simulate
from tiltcan.sim.library import RIGS, Case

# as `tiltcan calibrate --fit accel` writes it (the simulator's accelerometer offsets are +0.03, -0.02)
CALIBRATED = AccelSettings(offset_x=0.03, offset_y=-0.02, offset_x_sigma=2e-4, offset_y_sigma=4e-4, calibrated=True)


def _events(r) -> tuple[np.ndarray, ...]:
    kind = np.concatenate([np.zeros(r.pendulum_t.size), np.ones(r.gyro_t.size), np.full(r.accel_t.size, 2.0)])
    t = np.concatenate([r.pendulum_t, r.gyro_t, r.accel_t])
    a = np.concatenate([r.pendulum_deg, r.gyro_dps, r.accel_x])
    b = np.concatenate([np.full(r.pendulum_t.size, np.nan), np.full(r.gyro_t.size, np.nan), r.accel_y])
    o = np.lexsort((kind, t))
    return kind[o].astype(np.int8), t[o], a[o], b[o]


@functools.lru_cache(maxsize=None)
def _case(name: str):
    """(settings, events) of one simulated log with the rig's true pendulum parameters."""
    if name == "faults":  # gaps (the IMU silent 10-12 s), loss, garbage; the defaults
        r = simulate("faults", seconds=14.0, seed=5)
        return dataclasses.replace(EstimationSettings(), accel=CALIBRATED), _events(r)
    cls, variant, vib, rig = name.split("/")
    lrig = next(x for x in RIGS if x.name == rig)
    r = Case(cls, variant, vib, lrig, 2, {"chirp": 24.0, "staircase": 12.0}.get(cls, 13.0)).simulate()
    n = r.rig.normalised()
    s = dataclasses.replace(EstimationSettings(), accel=CALIBRATED, pendulum=PendulumSettings(
        damping=n["damping"], inertia=n["inertia"], lever=r.rig.l12 / r.rig.gravity))
    return s, _events(r)


CASES = ("static/hold10s@7.5/ride/B", "static/hold10s@7.5/none/C", "chirp/sweep/idle/A", "sigmoid/up/ride/C",
         "staircase/a/idle/B", "faults")


def test_the_compiled_kernel_is_built() -> None:
    """hatch_build.py compiles it at install; a machine without a compiler falls back to the
    streaming methods (the same values, slower). Under CI=true a missing kernel is a failure."""
    if batch_adaptive.run_kernel is None:
        reason = "tiltcan.estimation.batch._adaptive_kernel is not built (reinstall: make venv)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true: {reason}", pytrace=False)
        pytest.skip(reason)


@pytest.mark.parametrize("name", CASES)
def test_the_hot_path_equals_the_streaming_methods_bit_for_bit(name: str) -> None:
    if batch_adaptive.run_kernel is None:  # fast would then be the streaming methods themselves
        pytest.skip("the compiled kernel is not built (test_the_compiled_kernel_is_built says so)")
    s, ev = _case(name)
    n = ev[0].size
    sparse = np.unique(np.r_[np.arange(3, n, 97), np.arange(0, n, 1013), n - 1])
    fast = adaptive_angles(s, *ev, reads=sparse)
    assert np.array_equal(fast, adaptive_angles(s, *ev, reads=sparse, fast=False), equal_nan=True)
    dense = adaptive_angles(s, *ev, fast=False)
    assert np.array_equal(fast, dense[sparse], equal_nan=True)
    assert np.array_equal(adaptive_angles(s, *ev), dense, equal_nan=True)
    assert np.isfinite(dense).mean() > 0.99


def test_the_cases_pass_through_every_hand_over() -> None:
    """Stillness starts and ends, blocks close, the filter updates, a gap restarts it: each is
    handed from the hot path to the streaming object, so each is compared above."""
    seen = {"still": 0, "ended": 0, "gap": 0}
    for name in CASES:
        s, (kind, t, a, b) = _case(name)
        est = AdaptiveTilt(s.adaptive, s.pendulum, s.still, s.accel)
        last_g, was_still = -np.inf, False
        for k, tt, x, y in zip(kind.tolist(), t.tolist(), a.tolist(), b.tolist()):
            if k == 1:
                gap = tt - last_g > s.gap_s
                seen["gap"] += gap and last_g > -np.inf
                est.on_gyro(tt, x, gap)
                last_g = tt
            elif k == 0:
                est.on_pendulum(tt, x)
            else:
                est.on_accel(x, y)
            now = est.still.still
            seen["still"] += now and not was_still
            seen["ended"] += was_still and not now
            was_still = now
    assert seen["still"] >= 2 and seen["ended"] >= 2 and seen["gap"] >= 1, seen


@pytest.mark.parametrize("name", ["static/hold10s@7.5/ride/B", "faults"])
def test_the_twin_reads_what_the_bank_reports(name: str) -> None:
    """BatchBank.adaptive_at at every event against EstimatorBank.estimates().adaptive, with a
    mounting offset: the bank's own acceptance and gap rule, not the test's."""
    s, (kind, t, a, b) = _case(name)
    s = dataclasses.replace(s, mount_offset=0.25, primary="adaptive")  # the bank runs it as the primary only
    bank = EstimatorBank(s)
    want = np.empty(kind.size)
    for i, (k, tt, x, y) in enumerate(zip(kind.tolist(), t.tolist(), a.tolist(), b.tolist())):
        (bank.on_pendulum(tt, x) if k == 0 else bank.on_gyro(tt, x) if k == 1 else bank.on_accel(tt, x, y))
        want[i] = bank.estimates().adaptive
    twin = BatchBank(BatchInputs.from_events(kind, t, a, b))
    every = np.arange(-1, kind.size)
    got = twin.adaptive_at(s, every)
    assert np.isnan(got[0])
    assert np.array_equal(got[1:], want, equal_nan=True)
    assert np.isfinite(want).mean() > 0.99
