"""evaluate on long logs (issue 21): figures draw a bounded number of points, the numbers use
every point, and the sweep figure's per-cycle RMS matches a hand computation."""

from __future__ import annotations

import numpy as np

from tiltcan.evaluation import Series
from tiltcan.evaluation.plots import BUCKETS, envelope, sweep_errors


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


def test_a_figure_set_holds_no_line_of_the_logs_length(tmp_path) -> None:
    """plots.prepare reduces the series (so evaluate can drop them before matplotlib): every
    array it keeps is at most MAX_POINTS long, the band's extremes are the series', and
    plots.write draws the figures from it alone."""
    from types import SimpleNamespace

    import pytest

    from tiltcan.evaluation import plots
    from tiltcan.evaluation import score

    pytest.importorskip("matplotlib")
    rng = np.random.default_rng(5)
    t = np.arange(600_001) * 0.01  # 100 minutes at 100 Hz
    truth = 5.0 * np.sin(0.05 * t)
    series = {"TiltAngle": Series(t, truth + rng.normal(0.0, 0.05, t.size)),
              "TiltKalman": Series(t[::50], truth[::50] + 0.2)}  # 12,001 points: drawn as a line
    series["TiltAngle"].value[300_000] = 3.0 + truth[300_000]  # an error spike of 3 deg
    ev = SimpleNamespace(series=series, reference=Series(t, truth), reference_name="true tilt")
    scores = score(series, ev.reference, settle_s=1.0)
    fs = plots.prepare(ev, scores, settle_s=1.0, title="long")
    del ev, series

    def arrays(x):
        if isinstance(x, np.ndarray):
            yield x
        elif isinstance(x, (tuple, list)):
            for y in x:
                yield from arrays(y)
        elif isinstance(x, dict):
            for y in x.values():
                yield from arrays(y)
        elif hasattr(x, "__dataclass_fields__"):
            for name in x.__dataclass_fields__:
                yield from arrays(getattr(x, name))

    sizes = [a.size for a in arrays(fs)]
    assert sizes and max(sizes) <= plots.MAX_POINTS
    angle = next(e for e in fs.estimators if e.name == "TiltAngle")
    assert isinstance(angle.error, plots.Band) and float(np.nanmax(angle.error.hi)) == pytest.approx(3.0, abs=0.25)
    kalman = next(e for e in fs.estimators if e.name == "TiltKalman")
    assert not isinstance(kalman.estimate, plots.Band) and kalman.estimate[0].size == 12_001 - 2
    written = plots.write(fs, tmp_path)
    assert sorted(p.name for p in written) == ["errors.png", "estimator-TiltAngle.png", "estimator-TiltKalman.png"]
    assert all(p.stat().st_size > 10_000 for p in written)
