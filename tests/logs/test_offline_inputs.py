"""The input stage's array fast path against its frame-by-frame path (InputState itself)."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.config import load_settings
from tiltcan.offline import inputs as offline_inputs
from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.plan import BatchPlan
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames


def _run(fa: FrameArrays, fast: bool, monkeypatch) -> offline_inputs.InputResult:
    if not fast:
        monkeypatch.setattr(offline_inputs, "_all_accepted", lambda *a, **k: None)
    result = offline_inputs.run_inputs(fa, BatchPlan(load_settings()))
    monkeypatch.undo()
    return result


@pytest.mark.parametrize("scenario, seconds", [("bench", 3.0), ("faults", 12.5), ("sigmoid-idle", 3.0)])
def test_fast_path_equals_the_store_frame_by_frame(scenario, seconds, monkeypatch):
    fa = FrameArrays.from_messages(iter_frames(simulate(scenario, seconds=seconds, seed=4)))
    calls = []
    real = offline_inputs._all_accepted
    def spy(*args):
        out = real(*args)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(offline_inputs, "_all_accepted", spy)
    fast = offline_inputs.run_inputs(fa, BatchPlan(load_settings()))
    monkeypatch.undo()
    slow = _run(fa, False, monkeypatch)
    assert sum(calls) >= 3  # the fast path took at least three of the four inputs
    for name in fast.streams:
        a, b = fast.streams[name], slow.streams[name]
        assert np.array_equal(a.index, b.index) and np.array_equal(a.t, b.t)
        assert np.array_equal(a.period, b.period, equal_nan=True), name
    for key in fast.events:
        assert np.array_equal(fast.events[key], slow.events[key]), key
    assert fast.reasons == slow.reasons
    if scenario == "faults":
        assert fast.events["frames_lost"].sum() > 100  # losses and the 2 s IMU gap counted
