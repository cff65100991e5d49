"""The estimates the batch engine exempts from its rounding-boundary check
(``tiltcan.offline.estimates._EXACT``) are bit-identical to the streaming bank's.

The engine uses its twins only when no encoded value lies within the twins' tolerance of a
rounding boundary; otherwise it replays the whole log through the stream. On long logs some
tick nearly always lies that close for some value (a 300 s log has ~30,000 ticks per
signal), so a value the twins compute with other float operations would send fleet-sized
logs down the slow path. The exemption is sound only if these values are *equal*, not
close: that is tested here against the stream on every sample of several scenarios.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tiltcan.config import load_settings
from tiltcan.estimation.algorithms import accel_tilt
from tiltcan.estimation.batch.run import accel_tilts
from tiltcan.estimation.settings import AccelSettings
from tiltcan.logs import FrameWriter
from tiltcan.offline import estimates
from tiltcan.offline.engine import ticks
from tiltcan.offline.inputs import run_inputs
from tiltcan.offline.plan import BatchPlan
from tiltcan.offline.readers import read_arrays
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames


def _streams_and_ticks(tmp_path: Path, scenario: str, seconds: float, seed: int):
    """(settings, the input streams, events fed before each tick) of a simulated log, as the engine sees it."""
    log = tmp_path / "in.log"
    with FrameWriter(log) as w:
        for f in iter_frames(simulate(scenario, seconds=seconds, seed=seed)):
            w.write(f)
    settings = load_settings()
    fa = read_arrays(log)
    pipe = BatchPlan(settings)
    inputs = run_inputs(fa, pipe)
    _, fed, _ = ticks(pipe, fa, inputs.start)
    return settings, inputs.streams, fed


def test_accel_tilt_per_sample_is_the_streams_scalar_function() -> None:
    rng = np.random.default_rng(11)
    ax = np.concatenate([rng.normal(0, 5, 20000), [0.0, -0.0, 9.81, -9.81, 1e-300]])
    ay = np.concatenate([rng.normal(9.81, 3, 20000), [9.81, -9.81, 0.0, -0.0, -1e-300]])
    want = np.array([accel_tilt(x, y) for x, y in zip(ax.tolist(), ay.tolist())])
    assert np.array_equal(accel_tilts(ax, ay), want)


# the accelerometer calibrated as `tiltcan calibrate --fit accel` writes it, so that adaptive's
# still fusion takes the accelerometer too (uncalibrated it averages the filter alone)
_CALIBRATED = AccelSettings(offset_x=0.03, offset_y=-0.02, offset_x_sigma=2e-4, offset_y_sigma=4e-4, calibrated=True)


@pytest.mark.parametrize("scenario, seed, accel", [("bench", 1, None), ("rider-lean", 2, None), ("faults", 3, None),
                                                   ("static", 4, _CALIBRATED), ("faults", 5, _CALIBRATED)])
def test_exempt_fields_equal_the_stream_exactly(tmp_path: Path, scenario: str, seed: int,
                                                accel: AccelSettings | None) -> None:
    settings, streams, fed = _streams_and_ticks(tmp_path, scenario, 8, seed)
    # adaptive runs (and is exact) only as the primary
    e = dataclasses.replace(settings.estimation, primary="adaptive", accel=accel or settings.estimation.accel)
    twins, _, used = estimates.sample_estimates(e, streams, fed, "twins")
    stream, _, _ = estimates.sample_estimates(e, streams, fed, "replay")
    assert used == "twins"
    for name in sorted(estimates._EXACT):
        i = estimates.FIELDS.index(name)
        assert np.array_equal(twins[:, i], stream[:, i], equal_nan=True), name
        assert np.isfinite(stream[:, i]).sum() > 100, name


def test_a_tick_near_a_boundary_replays_the_stream_up_to_it_only(tmp_path: Path, monkeypatch) -> None:
    """The ticks up to the last uncertain one come from the stream, the rest from the twins."""
    settings, streams, fed = _streams_and_ticks(tmp_path, "bench", 6, 4)
    twins, twins_asin, _ = estimates.sample_estimates(settings.estimation, streams, fed, "twins")
    stream, stream_asin, _ = estimates.sample_estimates(settings.estimation, streams, fed, "replay")
    mid = fed.size // 2
    kalman = estimates.FIELDS.index("kalman")
    assert not np.array_equal(twins[:, kalman], stream[:, kalman], equal_nan=True)  # the halves can be told apart
    monkeypatch.setattr(estimates, "_last_near_boundary", lambda est, names=(): mid)
    est, asin, used = estimates.sample_estimates(settings.estimation, streams, fed, "auto")
    assert used == "replay+twins"
    assert np.array_equal(est[: mid + 1], stream[: mid + 1], equal_nan=True)
    assert np.array_equal(est[mid + 1 :], twins[mid + 1 :], equal_nan=True)
    assert np.array_equal(asin, np.concatenate([stream_asin[: mid + 1], twins_asin[mid + 1 :]]))


def test_the_boundary_search_finds_the_last_uncertain_tick() -> None:
    est = np.full((6, len(estimates.FIELDS)), 0.25 * estimates._SCALE)
    half = 0.5 * estimates._SCALE
    est[1, estimates.FIELDS.index("alg2")] = 3 * estimates._SCALE + half  # exactly on a boundary
    est[4, estimates.FIELDS.index("kalman")] = -7 * estimates._SCALE + half + 1e-13
    est[5, estimates.FIELDS.index("accel")] = half  # exact field: never uncertain
    est[5, estimates.FIELDS.index("alg1")] = np.nan
    assert estimates._last_near_boundary(est) == 4
    est[4, estimates.FIELDS.index("kalman")] = -7 * estimates._SCALE + half + 1e-6  # 1e-3 LSB away: certain
    assert estimates._last_near_boundary(est) == 1
