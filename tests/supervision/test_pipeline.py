"""Supervision inside the pipeline: the live daemon gives the outputs of process, what
TiltParams publishes, reloads, the state file at start, a failing fit."""

from __future__ import annotations

import dataclasses
import math

import pytest

from tests.live.fakes import FakeClock, FakeLink
from tiltcan.config import Settings, load_settings
from tiltcan.evaluation import decode_outputs
from tiltcan.live.daemon import Daemon
from tiltcan.logs.process import run_frames
from tiltcan.pipeline import Pipeline
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames
from tiltcan.supervision import update
from tiltcan.supervision.params import params_of
from tiltcan.supervision.state import SavedState
from tiltcan.supervision.supervisor import SupervisionIO
from tiltcan.wire import Codec

from .helpers import rig_params, settings_with

OFF = {"k": 1.4, "l": 0.6, "m": 1.4, "n": 1.0, "damping": 1.4, "inertia": 0.6, "lever": 1.4}
DIAG_C = Codec().message("TiltDiagC").frame_id  # the live load figures (SNA offline)


@pytest.fixture(scope="module")
def ride():
    res = simulate("rider-lean", seconds=20.0, seed=7)
    truth = rig_params(res)
    off = {k: v * OFF[k] for k, v in truth.items()}
    base = Settings(estimation=settings_with(off))
    sup = dataclasses.replace(base.supervision, enabled=True, window_s=6.0, interval_s=3.0, apply_after_s=1.5)
    frames = list(iter_frames(res))
    for msg in frames[1:]:  # off the 10 ms tick grid: no frame is stamped at a deadline (see below)
        msg.timestamp += 0.0003
    return frames, dataclasses.replace(base, supervision=sup), off


def _copy(frames):
    return [f.__copy__() for f in frames]


class _ExactClock(FakeClock):
    """The fake clock with wall = monotonic: frame stamps map back to the log's times exactly."""

    def __init__(self, t0: float) -> None:
        super().__init__(t0)
        self.wall_offset = 0.0

    def wall_at(self, t: float) -> float:
        return t


def test_the_live_daemon_gives_the_outputs_of_process(ride):
    """`tiltcan run` (the daemon's loop on a fake clock and bus, its first tick at the first
    frame, as process anchors there) and `tiltcan process` on the same frames: the same
    output frames, byte for byte, supervision's slices included -- they are counted in work,
    not time. TiltDiagC's live load figures (CPU, late-tick p99) are SNA offline, so it is left out."""
    frames, settings, _ = ride
    inline = Pipeline(settings)
    expected = [m for m in run_frames(inline, _copy(frames)) if m.arbitration_id != DIAG_C]

    clock = _ExactClock(frames[0].timestamp)
    link = FakeLink(clock)
    for msg in _copy(frames):
        link.schedule(msg.timestamp, msg)
    live_settings = dataclasses.replace(load_settings(overrides={"bus.interface": "fake", "daemon.log_level": "warning"}),
                                        estimation=settings.estimation, supervision=settings.supervision)
    daemon = Daemon(live_settings, clock=clock, bus_factory=link.factory)
    clock.at(frames[-1].timestamp, daemon.request_stop)
    assert daemon.run() == 0
    got = [m for _, m in link.sent if m.arbitration_id != DIAG_C and m.timestamp <= expected[-1].timestamp]
    sup = daemon.pipeline.supervisor
    assert inline.supervisor.updates >= 1 and inline.supervisor.slices > 100
    assert (sup.updates, sup.slices, sup.late) == (inline.supervisor.updates, inline.supervisor.slices,
                                                   inline.supervisor.late)
    assert daemon.scheduler.total_overruns == 0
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


def test_a_failing_fit_keeps_the_outputs_and_the_last_good_set(ride, caplog, monkeypatch):
    frames, settings, off = ride

    def broken(job):
        yield from ()
        raise RuntimeError("the fit broke")

    monkeypatch.setattr(update, "steps", broken)
    p = Pipeline(settings)
    series, _ = decode_outputs(run_frames(p, _copy(frames)))
    assert p.supervisor.failures >= 3 and p.supervisor.updates == 0
    assert params_of(p.bank.settings) == off
    assert len(series["TiltAngle"].t) > 1900  # 20 s of 10 ms frames, none lost to the failures
    assert any("keeping the last good parameters" in r.message for r in caplog.records)


def test_switching_supervision_off_publishes_sna_again(ride):
    frames, settings, _ = ride
    p = Pipeline(settings)
    list(run_frames(p, _copy(frames)))
    assert math.isfinite(p.bank.estimates().supervision_cost)
    p.reload(dataclasses.replace(settings, supervision=dataclasses.replace(settings.supervision, enabled=False)))
    est = p.bank.estimates()
    assert p.supervisor is None and math.isnan(est.supervision_cost) and est.supervision_updates == 0
