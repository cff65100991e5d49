"""The batch engine's array shortcuts against the plain forms they stand in for (bit for bit)."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.estimation.batch.core import regular_schedule, schedule
from tiltcan.estimation.batch.frontend import running_sums


def _times(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    base = np.arange(n) * 1e-3
    if kind == "jitter":
        return base + rng.uniform(0.0, 2e-4, n)
    if kind == "gap":
        t = base + rng.uniform(0.0, 2e-4, n)
        t[n // 2:] += 0.3  # an update a whole period late: the shortcut must decline or agree
        return t
    if kind == "ties":
        return np.round(base + rng.uniform(0.0, 3e-3, n), 3)
    return np.sort(rng.uniform(0.0, 30.0, n))


@pytest.mark.parametrize("kind", ["jitter", "gap", "ties", "random"])
@pytest.mark.parametrize("hz", [50.0, 49.9, 333.0, 1000.0, 7.0])
def test_regular_schedule_is_the_loops_schedule_or_declines(kind: str, hz: float) -> None:
    rng = np.random.default_rng(11)
    for n in (2, 3, 40, 3000):
        t = _times(kind, n, rng)
        t.sort()
        got = regular_schedule(t, hz)
        loop = schedule(t.tolist(), hz)
        assert np.array_equal(schedule(t.tolist(), hz, sorted_times=True), loop)
        if got is not None:
            assert np.array_equal(got, loop)
    if kind == "jitter" and hz == 50.0:
        assert regular_schedule(_times("jitter", 3000, rng), hz) is not None  # the usual log takes it


@pytest.mark.parametrize("cols", [1, 2, 7, 46, 64, 65, 130])
def test_running_sums_are_numpys_accumulate(cols: int) -> None:
    rng = np.random.default_rng(cols)
    parts = tuple(rng.standard_normal((57, cols)) * 10.0 ** rng.integers(-8, 8, (57, cols)) for _ in range(3))
    rows = rng.integers(0, 57, 500)
    at = rng.integers(0, cols, 500)
    for got, p in zip(running_sums(parts, rows, at), parts):
        want = np.add.accumulate(p, axis=1)[rows, at]
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
