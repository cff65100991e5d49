"""The seam where the estimator bank plugs into the batch engine.

:func:`sample_estimates` takes the accepted samples of every input (arrival order is
the file index) and the tick positions (how many frames were fed before each tick),
and returns the bank's :class:`Estimates` at every tick plus the asin flag each tick
took.

Two ways, one result. The batch twins (``tiltcan.estimation.batch``, issue 9) agree
with the streaming bank to 1e-9 deg, not to the last bit; the output is quantised
(0.001 deg), so a twin's value is used only when every value that gets encoded is
clear of a rounding boundary of its signal by more than that tolerance. Otherwise
(and for settings the twins do not model) the samples are replayed through the
streaming :class:`EstimatorBank` in a tight loop: exact by construction.

Some values are bit-identical to the stream's (``_EXACT``, tested): the accelerometer
and pendulum angles (the stream's own float operations) and ``adaptive`` (its twin feeds
the streaming estimator object, with the usual samples' float operations repeated in order
in locals, ``estimation/batch/adaptive.py``). With the output FIR on, every angle goes
through the batch FIR, which sums in another order: then none is exempt.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from tiltcan.estimation import EstimatorBank, Estimates

if TYPE_CHECKING:
    from tiltcan.estimation.batch import BatchInputs
    from tiltcan.offline.turn import TurnTrace
    from tiltcan.estimation.settings import EstimationSettings
    from tiltcan.offline.inputs import InputStream

FIELDS = Estimates._fields
_KIND = {"pendulum": 0, "gyro": 1, "accel": 2}
_VEHICLE = {"speed": (3, "VehicleSpeed"), "yaw": (4, "YawRate")}  # with turn compensation only
TWIN_TOLERANCE_DEG = 1e-9  # tests/estimation/test_batch.py: twins vs the streaming bank
_ENCODED = ("accel", "pendulum", "alg1", "alg2", "alg3", "kalman", "rate", "gyro_bias")
# computed by the twins with the stream's own float operations (bit-identical, tested in
# tests/logs/test_batch_exact_fields.py): no rounding boundary can split them
_EXACT = frozenset({"accel", "pendulum", "adaptive"})
_UNCERTAIN = tuple(n for n in _ENCODED if n not in _EXACT)
_SCALE = 0.001  # deg and deg/s of TiltEstimate, TiltAlgorithms*, DiagGyroBias


class _Events:
    """Accepted samples of the bank's inputs, merged in arrival (file) order: ``index`` (file
    index) and ``kind`` per event; each input's own arrays, and ``t``, ``a``, ``b`` merged
    (built on first use: only the stream replay reads them)."""

    def __init__(self, streams: "dict[str, InputStream]", vehicle: bool = False) -> None:
        self.inputs = []
        kinds = dict(_KIND)
        for name in _KIND:
            s = streams[name]
            if name == "accel":
                a, b = s.values["AccelX"], s.values["AccelY"]
            else:
                a = s.values["PendulumAngle" if name == "pendulum" else "GyroRate"]
                b = None
            self.inputs.append((s.t, a, b))
        if vehicle:  # VehicleSpeed and YawRate for the bank's turn compensation (kinds 3, 4)
            for name, (code, signal) in _VEHICLE.items():
                self.inputs.append((streams[name].t, streams[name].values[signal], None))
                kinds[name] = code
        sizes = [s.index.size for s in (streams[name] for name in kinds)]
        index = np.concatenate([streams[name].index for name in kinds])
        self._order = order = np.argsort(index, kind="stable")
        self.index = index[order]
        self.kind = np.repeat(np.array(list(kinds.values()), dtype=np.int8), sizes)[order]
        self.row = np.concatenate([np.arange(n) for n in sizes])[order]  # row in its input's arrays

    def merged(self, k: int) -> np.ndarray:
        """Column ``k`` (0 t, 1 a, 2 b: AccelY, nan for the others) in feed order."""
        cols = [c[k] if c[k] is not None else np.full(c[0].size, np.nan) for c in self.inputs]
        return np.concatenate(cols)[self._order]

    def batch_inputs(self) -> "BatchInputs":
        """The same as ``BatchInputs.from_events(kind, t, a, b)``: each input's rows as they came."""
        from tiltcan.estimation.batch import BatchInputs

        from tiltcan.estimation.batch.inputs import OTHER

        (pt, pv, _), (gt, gv, _), (at, ax, ay) = (tuple(np.ascontiguousarray(x, dtype=np.float64)
                                                       if x is not None else None for x in c) for c in self.inputs[:3])
        other = self.kind > 2  # vehicle samples: events that change no estimate of the twins' bank
        if not other.any():
            return BatchInputs(pt, pv, gt, gv, at, ax, ay, self.kind, self.row, np.empty(0))
        kind, row = self.kind.copy(), self.row.copy()
        kind[other] = OTHER
        row[other] = np.arange(int(other.sum()))
        return BatchInputs(pt, pv, gt, gv, at, ax, ay, kind, row, self.merged(0)[other])


def sample_estimates(settings: "EstimationSettings", streams: "dict[str, InputStream]",
                     ticks_at: np.ndarray, engine: str = "auto", turn: "TurnTrace | None" = None
                     ) -> tuple[np.ndarray, np.ndarray, str]:
    """(estimates [n_ticks, len(FIELDS)], asin flag per tick, which engine gave them).

    ``engine``: "auto" (twins when provably exact, else replay), "twins" or "replay".
    ``turn``: the compensator's pass over the log (tiltcan.offline.turn), None when it never runs."""
    ev = _Events(streams, vehicle=turn is not None)
    fed_before = np.searchsorted(ev.index, ticks_at, side="left")  # events fed before each tick
    if engine != "replay":
        twin = _twins(settings, ev, fed_before, turn)
        if twin is not None:
            last = -1 if engine == "twins" else _last_near_boundary(twin[0], _encoded(settings))
            if last < 0:
                return twin[0], twin[1], "twins"
            # the stream up to the last tick whose value the twins cannot round with certainty;
            # after it the twins' values round as the stream's do
            head, head_asin = _replay(settings, ev, fed_before[: last + 1])
            est, asin = twin
            est[: last + 1], asin[: last + 1] = head, head_asin
            return est, asin, "replay" if last + 1 == fed_before.size else "replay+twins"
    est, asin = _replay(settings, ev, fed_before)
    return est, asin, "replay"


def _twins(settings: "EstimationSettings", ev: _Events, fed_before: np.ndarray,
           turn: "TurnTrace | None" = None) -> tuple[np.ndarray, np.ndarray] | None:
    from tiltcan.estimation.batch import VALUES, BatchBank
    from tiltcan.estimation.batch.result import take

    bank = BatchBank(ev.batch_inputs())
    bank.turn = turn
    res = bank.run(settings, tuple(n for n in VALUES if n != "adaptive"))
    e = fed_before - 1
    seen = e >= 0
    ee = np.maximum(e, 0)
    initial = EstimatorBank(settings).estimates()
    n = fed_before.size
    est = np.empty((n, len(FIELDS)))
    sources = res.sources  # per value: (values per source sample, source index per event)
    for i, name in enumerate(FIELDS):
        if name in sources:
            values, src = sources[name]
            picked = take(values, src[ee]) if src.size else np.full(n, np.nan)
            est[:, i] = np.where(seen, picked, getattr(initial, name))
        else:
            est[:, i] = float(getattr(initial, name))
    if settings.primary == "adaptive":  # its streaming object, read at the ticks only
        est[:, FIELDS.index("adaptive")] = bank.adaptive_at(settings, e)
    k, l, m, nn = res.alg3_params
    for name, value in (("k", k), ("l", l), ("m", m), ("n", nn)):
        est[:, FIELDS.index(name)] = value
    c = np.searchsorted(np.flatnonzero(res.clipped), fed_before, side="left")  # clipped events before each tick
    asin = c > np.concatenate(([0], c[:-1]))
    return est, asin


def _encoded(settings: "EstimationSettings") -> tuple[str, ...]:
    """The encoded values a twin may round otherwise than the stream: all but the exact ones
    (every one with the output FIR on); the primary among them when it is none of _ENCODED."""
    names = _ENCODED + ((settings.primary,) if settings.primary not in _ENCODED else ())
    if settings.output_filter.enabled:
        return names
    return tuple(n for n in names if n not in _EXACT)


def _last_near_boundary(est: np.ndarray, names: tuple[str, ...] = _UNCERTAIN) -> int:
    """The last tick at which one of the encoded values ``names`` lies within the twins'
    tolerance of a rounding boundary (-1: none); there the stream alone decides the bytes."""
    margin = 2 * TWIN_TOLERANCE_DEG / _SCALE
    last = -1
    for name in names:
        x = est[:, FIELDS.index(name)] / _SCALE
        with np.errstate(invalid="ignore"):
            near = np.flatnonzero(np.abs(x - np.floor(x) - 0.5) < margin)  # nan compares False
        if near.size:
            last = max(last, int(near[-1]))
    return last


def _replay(settings: "EstimationSettings", ev: _Events, fed_before: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The streaming bank fed the same samples; read at every tick."""
    bank = EstimatorBank(settings)
    kinds, ts, va, vb = ev.kind.tolist(), ev.merged(0).tolist(), ev.merged(1).tolist(), ev.merged(2).tolist()
    on_p, on_g, on_a, on_v, on_r = bank.on_pendulum, bank.on_gyro, bank.on_accel, bank.on_speed, bank.on_yaw
    estimates, take = bank.estimates, bank.take_asin_saturated
    out, flags = [], []
    e = 0
    for stop in fed_before.tolist():
        while e < stop:
            k = kinds[e]
            if k == 0:
                on_p(ts[e], va[e])
            elif k == 1:
                on_g(ts[e], va[e])
            elif k == 2:
                on_a(ts[e], va[e], vb[e])
            elif k == 3:
                on_v(ts[e], va[e])
            else:
                on_r(ts[e], va[e])
            e += 1
        out.append(estimates())
        flags.append(take())
    est = np.array(out, dtype=np.float64).reshape(len(out), len(FIELDS))
    return est, np.array(flags, dtype=bool)
