"""Real clock, python-can virtual bus: the live daemon against ``tiltcan process``
on the same log (acceptance 1), output timing (acceptance 3), garbage inputs."""

from __future__ import annotations

import copy
import math
import random
import os
import subprocess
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
QUIET_HOST_P99_S = 0.0005  # a bare sleep loop keeping its deadlines within 0.5 ms (p99)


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
    assert keep.sum() > 400
    diff = a_live[keep] - np.interp(t_live[keep], t_ref, a_ref)
    rms = float(np.sqrt(np.mean(diff**2)))
    print(f"live vs process: RMS {rms:.4f} deg over {keep.sum()} outputs")
    assert rms < 0.05
    assert live.daemon.pipeline.counters.e2e_errors == 0


def _period_stats(times: list[float], nominal: float) -> tuple[float, float]:
    gaps = np.diff(np.array(times))
    return float(np.median(gaps)), float(np.percentile(np.abs(gaps - nominal), 99))


_NOISE_PROBE = """
import sys, time
n, period = int(sys.argv[1]), 0.002
t0 = time.monotonic(); late = []
for k in range(1, n + 1):
    due = t0 + k * period
    time.sleep(max(0.0, due - time.monotonic()))
    late.append(time.monotonic() - due)
late.sort()
print(late[int(0.99 * (n - 1))])
"""


def _start_noise_probe(seconds: float) -> subprocess.Popen:
    """A bare absolute-deadline sleep loop in its own process, running alongside the
    test: its p99 lateness is this host's scheduling noise at the time."""
    return subprocess.Popen([sys.executable, "-c", _NOISE_PROBE, str(int(seconds / 0.002))],
                            stdout=subprocess.PIPE, text=True)


def test_output_periods_on_the_virtual_bus(sigmoid_frames) -> None:
    """Acceptance 3 on the virtual bus: every output's median period within 1 % of
    its cycle time, no drift (mean), and the p99 deviation reported.

    In one process the player, the recorder and the daemon share a GIL and the CPU,
    so the p99 here measures the harness as much as the daemon: it is asserted
    loosely (no skipped or bunched cycles), and strictly (10 %) by the vcan tier,
    where the daemon runs alone against kernel timestamps. A median failure on a
    host too busy to keep a bare sleep loop on time is reported, not asserted.
    """
    frames = copy.deepcopy(sigmoid_frames[: len(sigmoid_frames) // 2])
    probe = _start_noise_probe(frames[-1].timestamp - frames[0].timestamp)
    chan = channel_name()
    outputs = {m.frame_id for m in CODEC.db.messages if m.senders == ["TILTCAN"]}
    with LiveDaemon(chan) as live, Recorder(chan, outputs) as rec:
        player = can.Bus(interface="virtual", channel=chan, preserve_timestamps=True)
        play(player, frames, lead_s=0.1, stamp=True, batch_s=0.002)
        player.shutdown()
    noise = float(probe.communicate(timeout=30)[0])
    by_id: dict[int, list[float]] = {}
    for m in rec.frames:
        by_id.setdefault(m.arbitration_id, []).append(m.timestamp)
    medians_off = []
    for msg in CODEC.db.messages:
        if msg.frame_id not in outputs:
            continue
        nominal = msg.cycle_time / 1000.0
        times = by_id[msg.frame_id]
        median, p99_dev = _period_stats(times, nominal)
        mean = (times[-1] - times[0]) / (len(times) - 1)
        print(f"{msg.name}: median {median * 1000:.3f} ms, p99 |dev| {p99_dev * 1000:.3f} ms, mean {mean * 1000:.4f} ms")
        # absolute deadlines: whatever the jitter, no drift and no lost or extra cycles
        assert abs(mean - nominal) <= 0.005 * nominal, msg.name
        assert p99_dev < 0.5 * nominal, msg.name  # nothing skipped, nothing bunched
        if abs(median - nominal) > 0.01 * nominal:
            medians_off.append(f"{msg.name} median {median * 1e3:.3f} ms")
    print(f"host sleep jitter p99 {noise * 1e3:.3f} ms, load {os.getloadavg()[0]:.2f}")
    if medians_off and noise > QUIET_HOST_P99_S:
        pytest.skip(f"host too busy to judge the median (bare sleep p99 {noise * 1e3:.2f} ms): {medians_off}")
    assert not medians_off, medians_off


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
    times = [m.timestamp for m in rec.frames]
    assert len(times) >= 0.95 * (times[-1] - times[0]) / 0.010  # outputs never stopped
