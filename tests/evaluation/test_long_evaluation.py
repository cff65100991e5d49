"""evaluate on long logs (issue 21): figures draw a bounded number of points, the numbers use
every point, and the sweep figure's per-cycle RMS matches a hand computation."""

from __future__ import annotations

import numpy as np

from tiltcan.evaluation import Series
from tiltcan.plots import MAX_POINTS, envelope, sweep_errors


def test_a_long_line_is_drawn_as_its_envelope() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(1_000_003) * 0.01
    v = rng.normal(size=t.size)
    v[123_457], v[876_543] = 9.0, -8.0  # one spike each way
    v[500_000:500_100] = np.nan  # a gap (SNA)
    tt, vv = envelope(t, v)
    assert tt.size <= MAX_POINTS
    assert np.all(np.diff(tt) >= 0)  # in time order
    assert 9.0 in vv and -8.0 in vv
    assert np.nanmax(vv) == np.nanmax(v) and np.nanmin(vv) == np.nanmin(v)
    short_t, short_v = envelope(t[:100], v[:100])
    assert np.array_equal(short_t, t[:100])
    assert np.array_equal(short_v, v[:100])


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
