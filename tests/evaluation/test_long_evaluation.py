"""evaluate on long logs (issue 21): figures draw a bounded number of points, the numbers use
every point, and the sweep figure's per-cycle RMS matches a hand computation."""

from __future__ import annotations

import numpy as np

from tiltcan.evaluation import Series
from tiltcan.plots import BUCKETS, envelope, sweep_errors


def test_a_long_line_is_drawn_as_its_min_max_band() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(1_000_003) * 0.01
    v = rng.normal(size=t.size)
    v[123_457], v[876_543] = 9.0, -8.0  # one spike each way
    v[500_000:501_000] = np.nan  # a gap (SNA) longer than a run
    tb, lo, hi = envelope(t, v)
    assert tb.size <= BUCKETS and np.all(np.diff(tb) > 0)
    assert np.nanmax(hi) == 9.0 and np.nanmin(lo) == -8.0
    assert np.isnan(lo).any() and np.isnan(hi).any()  # the gap stays a gap
    k = -(-t.size // BUCKETS)
    assert lo[3] == v[3 * k:4 * k].min() and hi[3] == v[3 * k:4 * k].max()  # a run by hand
    assert tb[3] == 0.5 * (t[3 * k] + t[4 * k - 1])


def test_sweep_errors_per_cycle_by_hand() -> None:
    t = np.arange(0.0, 3.0, 0.25)          # 12 samples
    ref = Series(t, np.zeros(t.size))
    s = Series(t, np.where(t < 1.0, 1.0, np.where(t < 2.0, 2.0, 4.0)))
    s.value[5] = np.nan                    # t = 1.25: no value, not an error
    crossings = np.array([0.0, 1.0, 2.0, 2.6])
    got = sweep_errors(s, ref, crossings)
    # cycle 0: errors 1 (4 samples); cycle 1: 2 (3 samples, one nan); cycle 2: t 2.0, 2.25, 2.5: 4
    assert np.allclose(got, [1.0, 2.0, 4.0])
    empty = sweep_errors(Series(t, np.full(t.size, np.nan)), ref, crossings)
    assert np.isnan(empty).all()
