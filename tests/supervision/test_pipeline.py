"""Supervision inside the pipeline: same outputs in run's worker and process, what
TiltParams publishes, reloads, the state file at start, a failing fit."""

from __future__ import annotations

import dataclasses
import math

import pytest

from tiltcan.config import Settings
from tiltcan.evaluation import decode_outputs
from tiltcan.logs.process import run_frames
from tiltcan.pipeline import Pipeline
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames
from tiltcan.supervision.params import params_of
from tiltcan.supervision.state import SavedState
from tiltcan.supervision.supervisor import SupervisionIO, worker_executor

from .helpers import rig_params, settings_with

OFF = {"k": 1.4, "l": 0.6, "m": 1.4, "n": 1.0, "damping": 1.4, "inertia": 0.6, "lever": 1.4}


@pytest.fixture(scope="module")
def ride():
    res = simulate("rider-lean", seconds=20.0, seed=7)
    truth = rig_params(res)
    off = {k: v * OFF[k] for k, v in truth.items()}
    base = Settings(estimation=settings_with(off))
    sup = dataclasses.replace(base.supervision, enabled=True, window_s=6.0, interval_s=3.0, apply_after_s=1.5)
    return list(iter_frames(res)), dataclasses.replace(base, supervision=sup), off


def _copy(frames):
    return [f.__copy__() for f in frames]


def _run(pipeline, frames, wait_for_worker=False):
    """process's loop; with ``wait_for_worker`` the worker is waited for at each apply
    point (a worker that keeps up, as in run on an idle core)."""
    out = []
    for msg in frames:
        while pipeline.next_due() <= msg.timestamp:
            if wait_for_worker:
                future, at = pipeline.supervisor.pending()
                if future is not None and pipeline.next_due() >= at:
                    future.result(timeout=60)
            out += pipeline.tick(pipeline.next_due())
        pipeline.feed(msg)
    return out


def test_the_worker_process_gives_the_outputs_of_process(ride):
    frames, settings, _ = ride
    inline = Pipeline(settings)
    expected = _run(inline, _copy(frames))
    pool = worker_executor()
    try:
        worker = Pipeline(settings, supervision=SupervisionIO(executor=pool))
        got = _run(worker, _copy(frames), wait_for_worker=True)
    finally:
        pool.shutdown()
    assert inline.supervisor.updates >= 1
    assert worker.supervisor.updates == inline.supervisor.updates
    assert worker.supervisor.late == 0
    assert len(got) == len(expected)
    assert all(a.arbitration_id == b.arbitration_id and a.data == b.data and a.timestamp == b.timestamp
               for a, b in zip(got, expected))


def test_tiltparams_publish_the_current_set_cost_and_count(ride):
    frames, settings, off = ride
    p = Pipeline(settings)
    series, bad = decode_outputs(run_frames(p, _copy(frames)))
    sup = p.supervisor
    assert bad == 0 and sup.updates >= 1
    cost = series["SupervisionCost"]
    assert math.isnan(cost.value[0])  # SNA until the first window's result
    assert cost.value[-1] == pytest.approx(sup.cost, abs=1e-3)  # 0.001 deg/s resolution
    assert series["SupervisionUpdates"].value[-1] == sup.updates
    for name in ("k", "l", "m", "n"):
        assert series[f"Param{name.upper()}"].value[0] == pytest.approx(off[name], abs=1e-6)
        assert series[f"Param{name.upper()}"].value[-1] == pytest.approx(sup.params[name], abs=1e-6)
    assert series["DiagLoopOverrun"].value.max() == 0


def test_a_reload_keeps_the_supervised_set_unless_the_parameters_changed(ride):
    frames, settings, off = ride
    p = Pipeline(settings)
    list(run_frames(p, _copy(frames)))
    supervised = dict(p.supervisor.params)
    assert supervised != off
    p.reload(dataclasses.replace(settings, outputs=dataclasses.replace(settings.outputs, diag_cycle_ms=200)))
    assert params_of(p.bank.settings) == supervised
    fresh = {**off, "k": 0.011, "damping": 0.025}
    p.reload(dataclasses.replace(settings, estimation=settings_with(fresh)))
    assert params_of(p.bank.settings) == fresh
    assert p.supervisor.params == fresh
    assert p.bank.estimates().k == 0.011


def test_a_saved_set_is_resumed_only_from_the_same_configured_set(ride):
    _, settings, off = ride
    saved = {**off, "k": 0.03, "inertia": 0.007}
    p = Pipeline(settings, supervision=SupervisionIO(saved=SavedState(saved, dict(off), updates=4)))
    assert params_of(p.bank.settings) == saved and p.supervisor.updates == 4
    assert p.bank.estimates().supervision_updates == 4
    other_base = {**off, "damping": 0.05}
    q = Pipeline(settings, supervision=SupervisionIO(saved=SavedState(saved, other_base, updates=4)))
    assert params_of(q.bank.settings) == off and q.supervisor.updates == 0


def test_a_failing_fit_keeps_the_outputs_and_the_last_good_set(ride, caplog):
    frames, settings, off = ride

    class Broken:
        def submit(self, fn, *args):
            raise RuntimeError("worker cannot start")

        def shutdown(self, wait=True, *, cancel_futures=False):
            pass

    p = Pipeline(settings, supervision=SupervisionIO(executor=Broken()))
    series, _ = decode_outputs(run_frames(p, _copy(frames)))
    assert p.supervisor.failures >= 3 and p.supervisor.updates == 0
    assert params_of(p.bank.settings) == off
    assert len(series["TiltAngle"].t) > 1900  # 20 s of 10 ms frames, none lost to the failures
    assert any("keeping the last good parameters" in r.message for r in caplog.records)
