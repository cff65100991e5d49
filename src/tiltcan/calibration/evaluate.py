"""The estimators run over a calibration segment, for many parameter sets: the one seam
between calibration and the estimator implementation.

``estimate`` returns every requested estimator's output at the potentiometer's sample
times for each of ``m`` settings, through the batch twins (:mod:`tiltcan.estimation.batch`, equal to the streaming bank
to 1e-9 deg); :func:`_run_many_streaming` is the streaming bank itself, the reference
the seam is tested against.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from tiltcan.calibration.data import Segment
from tiltcan.estimation.bank import EstimatorBank
from tiltcan.estimation.batch import BatchBank, BatchInputs
from tiltcan.estimation.settings import EstimationSettings

Array = NDArray[np.float64]

SETTLE_S = 1.0  # the first second of each log is not scored (filters start up)


def with_values(settings: EstimationSettings, keys: Sequence[str], values: Sequence[float]) -> EstimationSettings:
    """``settings`` with the dotted keys (``"pendulum.damping"``) set to ``values``."""
    tables: dict[str, dict[str, float]] = {}
    top: dict[str, float] = {}
    for key, value in zip(keys, values):
        table, _, name = key.rpartition(".")
        if table:
            tables.setdefault(table, {})[name] = value
        else:
            top[name] = value
    changes: dict[str, object] = dict(top)
    for table, fields in tables.items():
        sub = getattr(settings, table)
        kinds = {f.name: f.type for f in dataclasses.fields(sub)}
        cast = {k: (int(round(v)) if kinds[k] in (int, "int") else float(v)) for k, v in fields.items()}
        changes[table] = dataclasses.replace(sub, **cast)
    return dataclasses.replace(settings, **changes)


@lru_cache(maxsize=8)
def events(seg: Segment) -> tuple[tuple[int, float, float, float], ...]:
    """All samples of ``seg`` in time order as (kind, t, a, b); kind 0 pendulum, 1 gyro,
    2 accel, 3 pot (a = index of the pot sample). Ties keep the sensors' order."""
    parts = [
        (np.zeros(seg.pendulum_t.size), seg.pendulum_t, seg.pendulum, np.zeros(seg.pendulum_t.size)),
        (np.ones(seg.gyro_t.size), seg.gyro_t, seg.gyro, np.zeros(seg.gyro_t.size)),
        (np.full(seg.accel_t.size, 2.0), seg.accel_t, seg.accel_x, seg.accel_y),
        (np.full(seg.pot_t.size, 3.0), seg.pot_t, np.arange(seg.pot_t.size, dtype=float), np.zeros(seg.pot_t.size)),
    ]
    kind = np.concatenate([p[0] for p in parts])
    t = np.concatenate([p[1] for p in parts])
    a = np.concatenate([p[2] for p in parts])
    b = np.concatenate([p[3] for p in parts])
    order = np.lexsort((kind, t))
    return tuple(zip(kind[order].astype(int).tolist(), t[order].tolist(), a[order].tolist(), b[order].tolist()))


def _run_one(seg: Segment, settings: EstimationSettings, names: Sequence[str]) -> Array:
    bank = EstimatorBank(settings)
    out = np.full((len(names), seg.pot_t.size), np.nan)
    on_p, on_g, on_a, est = bank.on_pendulum, bank.on_gyro, bank.on_accel, bank.estimates
    for kind, t, a, b in events(seg):
        if kind == 0:
            on_p(t, a)
        elif kind == 1:
            on_g(t, a)
        elif kind == 2:
            on_a(t, a, b)
        else:
            e = est()
            out[:, int(a)] = [getattr(e, n) for n in names]
    return out


def _run_many_streaming(seg: Segment, settings: Sequence[EstimationSettings], names: Sequence[str]) -> Array:
    """The reference: the streaming bank, sample by sample. Shape (m, len(names), pot samples)."""
    return np.stack([_run_one(seg, s, names) for s in settings])


@lru_cache(maxsize=8)
def _batch_bank(seg: Segment) -> tuple[BatchBank, Array]:
    """The batch twin over ``seg`` (it caches the differentiators per window/prefilter) and the
    tick times that read it as a pot sample does: after every event stamped at or before it."""
    inputs = BatchInputs.from_arrays(pendulum=(seg.pendulum_t, seg.pendulum), gyro=(seg.gyro_t, seg.gyro),
                                     accel=(seg.accel_t, seg.accel_x, seg.accel_y))
    return BatchBank(inputs), np.nextafter(seg.pot_t, np.inf)


def _run_many(seg: Segment, settings: Sequence[EstimationSettings], names: Sequence[str]) -> Array:
    """The batch twins (tiltcan.estimation.batch, equal to the streaming bank to 1e-9 deg).
    Shape (m, len(names), pot samples)."""
    bank, ticks = _batch_bank(seg)
    out = np.empty((len(settings), len(names), ticks.size))
    for i, res in enumerate(bank.run_many(settings, tuple(names))):
        at = res.at_ticks(ticks, tuple(names))
        for j, n in enumerate(names):
            out[i, j] = at[n]  # mount_offset already subtracted, as EstimatorBank.estimates does
    return out


def estimate(seg: Segment, settings: Sequence[EstimationSettings], names: Sequence[str]) -> Array:
    """Every estimator in ``names`` at the pot's sample times, per settings: (m, len(names), T)."""
    return _run_many(seg, list(settings), list(names))


HOLDOUT_BLOCK_S = 0.5  # held-out checks: alternate 0.5 s blocks (a log's spectrum moves over time)


def scored(seg: Segment, part: str = "all") -> NDArray[np.bool_]:
    """The pot samples that count (after the settling time): ``all``, or ``fit`` / ``holdout``,
    the even / odd 0.5 s blocks of that span (both see every part of a sweep)."""
    if not seg.pot_t.size:
        return np.zeros(0, dtype=bool)
    t0 = seg.pot_t[0] + SETTLE_S
    keep = seg.pot_t >= t0
    if part == "all":
        return keep
    odd = (np.floor((seg.pot_t - t0) / HOLDOUT_BLOCK_S).astype(np.int64) % 2) == 1
    return keep & (odd if part == "holdout" else ~odd)


def rms_errors(segs: Sequence[Segment], settings: Sequence[EstimationSettings], names: Sequence[str],
               min_coverage: float = 0.9, part: str = "all") -> Array:
    """Eq. 23 per settings and estimator: RMS(theta_est - PotAngle) over every log's scored
    samples (``part``: see :func:`scored`), shape (m, len(names)). An estimator with a value
    on fewer than ``min_coverage`` of them scores +inf."""
    sq = np.zeros((len(settings), len(names)))
    count = np.zeros((len(settings), len(names)))
    total = 0
    for seg in segs:
        keep = scored(seg, part)
        est = estimate(seg, settings, names)[:, :, keep]
        err = est - seg.pot[keep]
        ok = np.isfinite(err)
        sq += np.where(ok, err * err, 0.0).sum(axis=2)
        count += ok.sum(axis=2)
        total += int(keep.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(sq / count)
    return np.where(count >= min_coverage * max(total, 1), rms, np.inf)
