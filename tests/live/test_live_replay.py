"""Real clock, python-can virtual bus: the live daemon against ``tiltcan process``
on the same log (acceptance 1), garbage inputs.

Output timing is not asserted here: on a shared host a wall-clock bound in the unit
tier fails with the host's load, not with the code. The schedule's logic (no drift,
no lost or bunched cycles, overruns counted) is tested with an injected clock in
``test_scheduler.py``; the periods on this virtual bus are measured by
``benchmarks/bench_live.py`` and on real SocketCAN by the vcan tier, each against the
floor of the same run."""

from __future__ import annotations

import copy
import math
import random
import sys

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


@pytest.fixture(autouse=True)
def short_gil_switch():
    """Daemon, player and recorder share one GIL here (a real daemon runs alone):
    switch threads every 0.5 ms instead of 5 ms so none waits long for another."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(old)


@pytest.fixture(scope="module")
def sigmoid_frames() -> list[can.Message]:
    return list(iter_frames(simulate("sigmoid", seconds=5, seed=1)))


def test_live_outputs_match_process_on_the_same_log(sigmoid_frames) -> None:
    ref_pipeline = Pipeline(LiveDaemon(channel_name()).settings)
    ref = [m for m in run_frames(ref_pipeline, copy.deepcopy(sigmoid_frames)) if m.arbitration_id == ESTIMATE.frame_id]
    t_ref, a_ref, _ = _angles(ref, [m.timestamp for m in ref])

    chan = channel_name()
    with LiveDaemon(chan) as live, Recorder(chan, {ESTIMATE.frame_id}) as rec:
        player = can.Bus(interface="virtual", channel=chan, preserve_timestamps=True)
        result = play(player, copy.deepcopy(sigmoid_frames), lead_s=0.2, stamp=True)
        player.shutdown()
    assert result.sent == len(sigmoid_frames)
    assert live.code == 0
    # live outputs carry the wall time they were sent at: map into the log's time base
    times = [m.timestamp - result.start_wall + result.first_stamp for m in rec.frames]
    t_live, a_live, status = _angles(rec.frames, times)
    keep = np.isfinite(a_live) & (t_live > t_ref[0] + 0.5) & (t_live < t_ref[-1])
    keep &= np.isfinite(np.interp(t_live, t_ref, a_ref))
    assert keep.sum() > 250  # ~450 at 100 Hz over the window; fewer when the host starves the thread
    diff = a_live[keep] - np.interp(t_live[keep], t_ref, a_ref)
    rms = float(np.sqrt(np.mean(diff**2)))
    print(f"live vs process: RMS {rms:.4f} deg over {keep.sum()} outputs")
    assert rms < 0.05
    assert live.daemon.pipeline.counters.e2e_errors == 0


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
        player = can.Bus(interface="virtual", channel=chan, preserve_timestamps=True)
        play(player, frames, lead_s=0.1, stamp=True)
        player.shutdown()
        assert live.thread.is_alive()
    c = live.daemon.pipeline.counters
    rejected = c.e2e_errors + c.invalid_frames
    assert rejected >= 0.9 * garbage
    assert live.daemon.counters.loop_errors == 0
    assert live.code == 0
    times = np.array([m.timestamp for m in rec.frames])
    # outputs never stopped: no gap near the 0.5 s an input takes to go stale (the rate
    # itself is the scheduler's, tested on an injected clock; on a loaded host it sags)
    assert len(times) > 100
    assert float(np.max(np.diff(times))) < 0.25
