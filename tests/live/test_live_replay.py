"""Real clock, python-can virtual bus: the live daemon against ``tiltcan process``
on the same log (acceptance 1), output timing (acceptance 3), garbage inputs."""

from __future__ import annotations

import copy
import math
import random
import statistics

import can
import numpy as np
import pytest

from tests.live.livebus import LiveDaemon, Recorder, channel_name
from tiltcan.live.replay import play
from tiltcan.logs.process import run_frames
from tiltcan.pipeline import Pipeline
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames
from tiltcan.wire import Codec

CODEC = Codec()
ESTIMATE = CODEC.message("TiltEstimate")
DIAG_A = CODEC.message("TiltDiagA")


def _angles(frames: list[can.Message], times: list[float]) -> tuple[np.ndarray, np.ndarray, list[int]]:
    t, a, s = [], [], []
    for ts, msg in zip(times, frames):
        values = CODEC.db.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
        angle = values["TiltAngle"]
        t.append(ts)
        a.append(float(angle) if values["TiltStatus"] in (0, 1) else math.nan)
        s.append(values["TiltStatus"])
    return np.array(t), np.array(a), s


@pytest.fixture(scope="module")
def sigmoid_frames() -> list[can.Message]:
    return list(iter_frames(simulate("sigmoid", seconds=5, seed=1)))


def test_live_outputs_match_process_on_the_same_log(sigmoid_frames) -> None:
    ref_pipeline = Pipeline(LiveDaemon(channel_name()).settings)
    ref = [m for m in run_frames(ref_pipeline, copy.deepcopy(sigmoid_frames)) if m.arbitration_id == ESTIMATE.frame_id]
    t_ref, a_ref, _ = _angles(ref, [m.timestamp for m in ref])

    chan = channel_name()
    with LiveDaemon(chan) as live, Recorder(chan, {ESTIMATE.frame_id}) as rec:
        player = can.Bus(interface="virtual", channel=chan)
        result = play(player, copy.deepcopy(sigmoid_frames), lead_s=0.2)
        player.shutdown()
    assert result.sent == len(sigmoid_frames)
    assert live.code == 0
    # live outputs carry the wall time they were sent at: map into the log's time base
    times = [m.timestamp - result.start_wall + result.first_stamp for m in rec.frames]
    t_live, a_live, status = _angles(rec.frames, times)
    keep = np.isfinite(a_live) & (t_live > t_ref[0] + 0.5) & (t_live < t_ref[-1])
    keep &= np.isfinite(np.interp(t_live, t_ref, a_ref))
    assert keep.sum() > 400
    diff = a_live[keep] - np.interp(t_live[keep], t_ref, a_ref)
    rms = float(np.sqrt(np.mean(diff**2)))
    print(f"live vs process: RMS {rms:.4f} deg over {keep.sum()} outputs")
    assert rms < 0.05
    assert live.daemon.pipeline.counters.e2e_errors == 0


def _period_stats(times: list[float], nominal: float) -> tuple[float, float]:
    gaps = np.diff(np.array(times))
    return float(np.median(gaps)), float(np.percentile(np.abs(gaps - nominal), 99))


def test_output_periods_on_the_virtual_bus(sigmoid_frames) -> None:
    chan = channel_name()
    with LiveDaemon(chan) as live, Recorder(chan) as rec:
        player = can.Bus(interface="virtual", channel=chan)
        play(player, copy.deepcopy(sigmoid_frames[: len(sigmoid_frames) // 2]), lead_s=0.1)
        player.shutdown()
    by_id: dict[int, list[float]] = {}
    for m in rec.frames:
        by_id.setdefault(m.arbitration_id, []).append(m.timestamp)
    for msg in CODEC.db.messages:
        if msg.senders != ["TILTCAN"]:
            continue
        nominal = msg.cycle_time / 1000.0
        median, p99_dev = _period_stats(by_id[msg.frame_id], nominal)
        print(f"{msg.name}: median {median * 1000:.3f} ms, p99 |dev| {p99_dev * 1000:.3f} ms")
        assert abs(median - nominal) <= 0.01 * nominal, msg.name
        assert p99_dev <= 0.10 * nominal, msg.name
    assert live.daemon.scheduler.total_overruns <= 2


def test_garbage_on_input_ids_is_survived_and_counted(sigmoid_frames) -> None:
    rng = random.Random(7)
    frames = copy.deepcopy(sigmoid_frames[:4000])
    garbage = 0
    for msg in frames:
        r = rng.random()
        if r < 0.05:
            msg.data = bytearray(rng.randbytes(8)); garbage += 1           # noqa: E702
        elif r < 0.07:
            msg.data = bytearray(rng.randbytes(rng.randrange(0, 8))); msg.dlc = len(msg.data); garbage += 1  # noqa: E702
    chan = channel_name()
    with LiveDaemon(chan) as live, Recorder(chan, {ESTIMATE.frame_id}) as rec:
        player = can.Bus(interface="virtual", channel=chan)
        play(player, frames, lead_s=0.1)
        player.shutdown()
        assert live.thread.is_alive()
    c = live.daemon.pipeline.counters
    rejected = c.e2e_errors + c.invalid_frames
    assert rejected >= 0.9 * garbage
    assert live.daemon.counters.loop_errors == 0
    assert live.code == 0
    times = [m.timestamp for m in rec.frames]
    assert max(np.diff(times)) < 0.015  # outputs never stopped
