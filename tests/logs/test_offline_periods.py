"""offline/periods.py against InputState.accept frame by frame: bit-identical periods and
end state, on schedules with stalls, catch-up bursts, outages (also close together and at
block boundaries), rate changes and repeated timestamps."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.offline.periods import span_periods
from tiltcan.pipeline.inputs import HOLD_FRAMES, SPAN_FRAMES, InputState
from tiltcan.pipeline.settings import InputSettings


def _schedule(seed: int) -> np.ndarray:
    """Strictly increasing receive times: 500/250/1000 Hz pieces, jitter, stalls with
    bursts, outages of 5-40 periods."""
    rng = np.random.default_rng(seed)
    t, out, period = 0.0, [], 0.002
    while len(out) < 3000:
        event = rng.random()
        if event < 0.01:
            period = float(rng.choice([0.001, 0.002, 0.004]))
        elif event < 0.03:
            t += period * rng.uniform(5, 40)  # an outage (or nearly one)
        elif event < 0.05:
            held = int(rng.integers(2, 80))    # a stall, then the held-back frames at once
            t += held * period
            out += [t + 1e-5 * k for k in range(held)]
            t = out[-1]
        t += period + rng.uniform(0, 3e-4)
        out.append(t)
    return np.maximum.accumulate(np.asarray(out)) + np.arange(len(out)) * 1e-9  # strictly increasing


def _stream(t: np.ndarray) -> tuple[InputState, np.ndarray]:
    state = InputState("x", InputSettings(), 0.1)
    after = []
    for tj in t.tolist():
        state.accept(tj)
        after.append(state.period)
    return state, np.asarray(after)


@pytest.mark.parametrize("seed", range(8))
def test_array_periods_are_the_stream_s_bit_for_bit(seed):
    t = _schedule(seed)
    state, after = _stream(t)
    found = span_periods(t)
    assert np.array_equal(found.period, after, equal_nan=True)
    assert found.intervals == state.intervals
    assert list(state.span_times) == t[found.anchor:].tolist()
    assert (found.block_max, found.prior_max) == (state.block_max, state.prior_max)


@pytest.mark.parametrize("at", [HOLD_FRAMES - 1, HOLD_FRAMES, HOLD_FRAMES + 1, 2 * HOLD_FRAMES, SPAN_FRAMES])
def test_an_outage_at_a_block_boundary(at):
    t = np.arange(400) * 0.002
    t[at:] += 0.05
    t[at + 3:] += 0.05  # a second outage 3 frames after the first
    _, after = _stream(t)
    found = span_periods(t)
    assert np.array_equal(found.period, after, equal_nan=True)


def test_repeated_timestamps_and_tiny_inputs():
    """Equal timestamps (a log of 1 ms resolution), and 1-3 frames."""
    t = np.floor(np.arange(600) * 0.0005 * 1000) / 1000
    for arr in (t, t[:1], t[:2], t[:3], np.array([0.0, 0.002, 0.5])):
        state, after = _stream(arr)
        found = span_periods(arr)
        assert np.array_equal(found.period, after, equal_nan=True)
        assert found.intervals == state.intervals and list(state.span_times) == arr[found.anchor:].tolist()


@pytest.mark.parametrize("seed", range(6))
def test_carried_periods_go_on_from_any_split_bit_for_bit(seed):
    """A chunk of frames after earlier ones (offline/chunked.py): carried_periods from the
    InputState the earlier frames left gives the stream's periods and end state, for splits
    anywhere (in a span, right after an outage, at and around block boundaries, one frame)."""
    from tiltcan.offline.periods import carried_periods

    t = _schedule(seed)
    _, after = _stream(t)
    rng = np.random.default_rng(100 + seed)
    splits = sorted({1, 2, 3, HOLD_FRAMES, HOLD_FRAMES + 1, 5 * HOLD_FRAMES - 1, *rng.integers(4, t.size - 2, 12).tolist()})
    for cut in splits:
        for stop in (cut + 1, cut + 2, min(cut + 700, t.size)):
            head, part = t[:cut], t[cut:stop]
            state, _ = _stream(head)
            got = carried_periods(part, state.frames, state.span_times, state.last_time, state.intervals,
                                  state.block_max, state.prior_max)
            assert np.array_equal(got.period, after[cut:stop], equal_nan=True), (cut, stop)
            end, _ = _stream(t[:stop])
            assert got.span_times == list(end.span_times), (cut, stop)
            assert got.intervals == end.intervals, (cut, stop)
            assert (got.block_max, got.prior_max) == (end.block_max, end.prior_max), (cut, stop)
