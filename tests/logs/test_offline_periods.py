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
