"""The input store's period estimate, and so its default deadline (3 periods), against the
sender's schedule: what a receiver stall and catch-up burst, a rate change and an outage
must do to it. Expectations come from the schedule the test itself builds, not from the code.

The scenario tests use only InputState's and Pipeline's public surface (no new names), so
they run against the old smoothed estimate too: the stall test fails there (period 1.59 ms,
deadline 4.77 ms; see docs/architecture.md, "Input deadlines").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiltcan.config import load_settings
from tiltcan.logs import run_frames
from tiltcan.pipeline import Pipeline
from tiltcan.pipeline.inputs import InputState
from tiltcan.pipeline.settings import InputSettings

P = 0.002  # 500 Hz


def _received(sent: list[float], stalls: list[tuple[float, float]], burst: float = 1e-5) -> list[float]:
    """Receive times: a frame sent during a stall [a, a + length) arrives when it ends, the
    held-back frames 10 us apart in order (the receiver, or canplayer, catching up)."""
    out = []
    for s in sent:
        r = s
        for a, length in stalls:
            if a <= s < a + length:
                r = a + length
        if out and r <= out[-1]:
            r = out[-1] + burst
        out.append(r)
    return out


def _fed(times: list[float]) -> tuple[InputState, list[float]]:
    state = InputState("gyro", InputSettings(), 0.1)
    after = []
    for t in times:
        state.accept(t)
        after.append(state.period)
    return state, after


def test_stalls_and_catch_up_bursts_do_not_shrink_the_deadline():
    """A loaded receiver: 20 stalls of 5 ms, 2 ms apart, each followed by a burst of the 2-3
    frames held back; the sender kept its 2 ms schedule. The deadline stays >= 3 x 2 ms after
    every frame, so the normal 5 ms gaps (the stalls themselves) never flag the input
    missing. The smoothed estimate fell to 1.59 ms (deadline 4.77 ms): missing at 5 ms."""
    sent = [i * P for i in range(1000)]
    stalls = [(1.0005 + k * 0.007, 0.005) for k in range(20)]
    times = _received(sent, stalls)
    state = InputState("gyro", InputSettings(), 0.1)
    for i, t in enumerate(times):
        state.accept(t)
        if i >= 16:
            assert state.period >= P * (1 - 1e-9), (i, state.period)
            assert not state.missing(t + 0.005, 0.0), (i, state.deadline())
    assert state.period == pytest.approx(P, rel=1e-9)  # the stalls are forgotten after


def test_stalls_through_the_pipeline_keep_the_gyro_fresh(sensors):
    """The same receive pattern as frames through Pipeline.feed (E2E on): never missing 5 ms
    after a frame, and no frame counted lost (none was)."""
    p = Pipeline(load_settings())
    frames = sensors.stream(0.0, 2.0, {"gyro": 500.0})
    times = _received([f.timestamp for f in frames], [(1.0005 + k * 0.007, 0.005) for k in range(20)])
    for f, t in zip(frames, times):
        f.timestamp = t
    gyro = p.inputs["gyro"]
    for f in frames:
        p.feed(f)
        assert not gyro.missing(f.timestamp + 0.005, 0.0), f.timestamp
    assert p.counters.frames_lost == 0 and gyro.period == pytest.approx(P, rel=1e-9)


@pytest.mark.parametrize("offset", range(64))
def test_a_burst_of_62_held_back_frames_at_any_alignment(offset):
    """A 124 ms stall at 500 Hz: 62 frames arrive 10 us apart (the longest burst the 64-frame
    hold outvotes, wherever it falls in a block): the period never drops below 2 ms."""
    sent = [i * P for i in range(300 + offset + 300)]
    stall = (300 + offset) * P + 0.0005
    times = _received(sent, [(stall, 62 * P)])
    _, after = _fed(times)
    assert min(after[17:]) >= P * (1 - 1e-9)
    assert after[-1] == pytest.approx(P, rel=1e-9)


def test_a_sender_that_slows_down_is_followed_within_16_frames():
    """500 -> 250 Hz: from the 16th frame at the new rate the period is the new 4 ms, and the
    input is never missing on the way (each 4 ms gap is inside the old 6 ms deadline)."""
    sent = [i * P for i in range(500)]
    first = len(sent)  # the first frame 4 ms after the one before
    sent += [sent[-1] + (i + 1) * 2 * P for i in range(200)]
    _, after = _fed(sent)
    assert after[first + 14] < 2 * P * (1 - 1e-6)  # the 15th: not yet
    for i in range(first + 15, len(sent)):
        assert after[i] == pytest.approx(2 * P, rel=1e-9), (i - first, after[i])
    state = InputState("gyro", InputSettings(), 0.1)
    for i, t in enumerate(sent):
        if i > 16:
            assert not state.missing(t - 1e-6, 0.0), i  # just before each frame arrives
        state.accept(t)


def test_a_sender_that_speeds_up_is_followed_within_144_frames():
    """250 -> 500 Hz: followed within 2 x 64 + 16 frames; until then the deadline errs long
    (never below 3 x the new period)."""
    sent = [i * 2 * P for i in range(300)]
    first = len(sent)
    sent += [sent[-1] + (i + 1) * P for i in range(400)]
    _, after = _fed(sent)
    assert all(a >= P * (1 - 1e-9) for a in after[1:])
    for i in range(first + 144, len(sent)):
        assert after[i] == pytest.approx(P, rel=1e-9), (i - first, after[i])


def test_an_outage_of_more_than_10_periods_is_still_an_outage():
    """500 Hz, then 30 ms (15 periods) without a frame: missing after 6 ms, all through
    the silence; after it the period is measured afresh (2 ms, not stretched by the gap)."""
    sent = [i * P for i in range(500)]
    back = sent[-1] + 0.030
    sent += [back + i * P for i in range(40)]
    state = InputState("gyro", InputSettings(), 0.1)
    for t in sent[:500]:
        state.accept(t)
    last = sent[499]
    assert not state.missing(last + 0.0059, 0.0)
    assert all(state.missing(last + d, 0.0) for d in (0.0061, 0.010, 0.029))
    for i, t in enumerate(sent[500:]):
        state.accept(t)
        assert state.period == pytest.approx(P, rel=1e-9), i


def test_lost_frames_are_counted_as_before(sensors):
    """E2E counters: single drops, a gap of 16 frames (counter delta 1: one lap of 15 read
    from the time) and one of 40; every dropped frame counted, none invented, also after
    a stall-and-burst just before a drop."""
    frames = sensors.stream(0.0, 3.0, {"gyro": 500.0})
    dropped = set(range(600, 601)) | set(range(700, 702)) | set(range(800, 816)) | set(range(1000, 1040))
    times = _received([f.timestamp for f in frames], [(1.6005, 0.005), (1.8005, 0.005)])
    for f, t in zip(frames, times):
        f.timestamp = t
    kept = [f for i, f in enumerate(frames) if i not in dropped]
    p = Pipeline(load_settings())
    for _ in run_frames(p, kept):
        pass
    assert p.counters.frames_lost == len(dropped)
    assert p.counters.e2e_errors == 0 and p.counters.inputs_used == len(kept)


@pytest.mark.parametrize("seed", range(6))
def test_the_span_is_exact_on_a_jittered_schedule(seed):
    """Receive jitter of up to 0.3 ms: a span is off by its end frames' jitter / 16 only,
    so the period (the largest span of ~64-128 frames) stays within 0.3 / 16 ms of 2 ms."""
    rng = np.random.default_rng(seed)
    sent = np.arange(2000) * P
    times = np.maximum.accumulate(sent + rng.uniform(0.0, 3e-4, sent.size))
    _, after = _fed(times.tolist())
    late = np.asarray(after[200:])
    assert (late >= P - 3e-4 / 16 - 1e-12).all() and (late <= P + 3e-4 / 16 + 1e-12).all()
    assert not math.isnan(after[1])
