"""The pipeline's input stage over arrays: route, shape, E2E, values, counters, store.

Frame-independent checks (ID, DLC, CRC, SNA, range) are vectorised. The alive
counter and the time-going-back check depend on what was accepted before, per input;
they run in one loop per input over the frames that passed, through the same
:class:`InputState` and :class:`CounterTracker` objects the streaming pipeline uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.wirevec import MessageLayout, crc8, raw, scaled
from tiltcan.offline.periods import carried_periods, span_periods
from tiltcan.pipeline.inputs import INPUT_MESSAGE, InputState, own_checks
from tiltcan.offline.vehicle import vehicle_frames, vehicle_input
from tiltcan.wire.counter import COUNTER_INVALID, COUNTER_MODULO, CounterVerdict

if TYPE_CHECKING:
    from tiltcan.offline.plan import BatchPlan

_REJECTED = (CounterVerdict.REPEATED, CounterVerdict.INVALID)


@dataclass
class InputStream:
    """One input's accepted frames: file index, time, the store's period after each, values."""

    name: str
    index: np.ndarray
    t: np.ndarray
    period: np.ndarray
    values: dict[str, np.ndarray]


@dataclass
class InputResult:
    streams: dict[str, InputStream]
    start: int | None               # index of the frame that starts the schedule
    events: dict[str, np.ndarray]   # per counter, int64 per frame (added at that frame)
    reasons: dict[str, int] = field(default_factory=dict)
    estimators: str = ""             # which way the estimates were computed (twins | replay)


def _count(reasons: dict[str, int], reason: str, n: int = 1) -> None:
    if n:
        reasons[reason] = reasons.get(reason, 0) + n


def run_inputs(fa: FrameArrays, plan: "BatchPlan") -> InputResult:
    """Every frame through the input stage, as ``Pipeline.feed`` would take them in order."""
    n = len(fa)
    ev = {k: np.zeros(n, dtype=np.int64) for k in ("e2e_errors", "frames_lost", "invalid_frames",
                                                  "ignored_frames", "bus_errors", "inputs_used",
                                                  "input_checksum", "input_counter", "input_quality")}
    reasons: dict[str, int] = {}
    ev["bus_errors"][fa.err] = 1
    route = np.full(n, -1, dtype=np.int8)
    names = list(INPUT_MESSAGE)
    standard = ~(fa.ext | fa.err)  # an error frame routes nowhere
    imap = plan.input_map
    for k, name in enumerate(names):
        if name in imap.own:
            route[(fa.fid == imap.own[name]) & standard] = k
    vehicle = vehicle_frames(fa, imap) if imap.vehicle else {}
    ignored = route < 0
    for sel in vehicle.values():
        ignored[sel] = False
    ignored &= ~fa.err
    ev["ignored_frames"][ignored] = 1
    finite = np.isfinite(fa.t)
    all_finite = bool(finite.all())
    routed = route >= 0
    for sel in vehicle.values():
        routed[sel] = True
    routed_ok = np.flatnonzero(routed & finite)
    start = int(routed_ok[0]) if routed_ok.size else None
    streams = {}
    for k, name in enumerate(names):
        sel = route == k
        if not all_finite:
            bad_t = np.flatnonzero(sel & ~finite)
            ev["invalid_frames"][bad_t] = 1
            _count(reasons, f"{name}: timestamp not finite", bad_t.size)
            sel &= finite
        if name in imap.vehicle:
            streams[name] = vehicle_input(fa, vehicle[name], imap.vehicle[name], plan.inputs[name], ev, reasons)
        else:
            streams[name] = _one_input(fa, np.flatnonzero(sel), name, plan, ev, reasons)
    return InputResult(streams, start, ev, reasons)


def _one_input(fa: FrameArrays, idx: np.ndarray, name: str, plan: "BatchPlan",
               ev: dict[str, np.ndarray], reasons: dict[str, int]) -> InputStream:
    message = plan.message(INPUT_MESSAGE[name])
    state = plan.inputs[name]
    length = message.length
    # the frame's shape (Codec.decode's order: kind, then DLC)
    # (each mask that selects nothing leaves the arrays as they are: no copies in the usual case)
    remote = fa.rtr[idx]
    if remote.any():
        _reject(ev, reasons, "invalid_frames", idx[remote], f"{name}: remote frame")
        idx = idx[~remote]
    nbytes = fa.nbytes[idx]
    wrong = nbytes != length
    if wrong.any():
        for nb in sorted(set(nbytes[wrong].tolist())):  # not np.unique: it imports numpy.ma (~13 ms)
            _reject(ev, reasons, "invalid_frames", idx[wrong & (nbytes == nb)],
                    f"{name}: DLC {int(nb)}, {message.name} has {length}")
        idx = idx[~wrong]
    data = fa.data[idx]
    crc_name, _counter_name = message.e2e_names()
    protected = crc_name is not None
    crc_on, e2e_on = own_checks(state.settings)
    if protected and crc_on:
        bad = crc8(message.frame_id, data) != data[:, 0]
        if bad.any():
            _reject(ev, reasons, "e2e_errors", idx[bad], f"{name}: bad CRC")
            ev["input_checksum"][idx[bad]] += 1
            idx, data = idx[~bad], data[~bad]
    # values: SNA, then range, signal by signal (the first failure names the frame)
    words = MessageLayout.words(data)
    values = {}
    ok = np.ones(idx.size, dtype=bool)
    for lim in plan.checked(message):
        v = scaled(lim, raw(lim, words))
        values[lim.name] = v
        is_sna = (v == lim.sna) if lim.sna is not None else np.zeros(v.shape, dtype=bool)
        out = ~is_sna & ~((lim.minimum <= v) & (v <= lim.maximum))
        if not (is_sna.any() or out.any()):
            continue
        _reject(ev, reasons, "invalid_frames", idx[ok & is_sna], f"{name}: {lim.name} is SNA")
        # the kind of fault without its value, as the streaming pipeline counts it
        _reject(ev, reasons, "invalid_frames", idx[ok & out],
                f"{name}: {lim.name} outside [{lim.minimum:g}, {lim.maximum:g}]")
        ok &= ~is_sna & ~out
    if not ok.all():
        idx, data = idx[ok], data[ok]
        values = {k: v[ok] for k, v in values.items()}
    counters = (data[:, 1] & 0x0F).astype(np.int64) if protected else None
    t = fa.t[idx]
    accepted, period = _sequential(t, counters if e2e_on else None, idx, name, state, ev, reasons)
    if not accepted.all():
        idx, t = idx[accepted], t[accepted]
        values = {k: v[accepted] for k, v in values.items()}
    ev["inputs_used"][idx] = 1
    return InputStream(name, idx, t, period, values)


def _reject(ev: dict[str, np.ndarray], reasons: dict[str, int], counter: str, where: np.ndarray, reason: str) -> None:
    ev[counter][where] += 1
    _count(reasons, reason, int(where.size))


def _sequential(t: np.ndarray, counters: np.ndarray | None, idx: np.ndarray, name: str, state: InputState,
                ev: dict[str, np.ndarray], reasons: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """The counter check and the store, in order (Pipeline.feed after decode)."""
    fast = _all_accepted(t, counters, state, ev["frames_lost"], idx)
    if fast is not None:
        return fast
    accepted = np.zeros(t.size, dtype=bool)
    periods = []
    tracker = state.counter
    lost = ev["frames_lost"]
    accept = state.accept
    ts = t.tolist()
    cs = counters.tolist() if counters is not None else None
    for j, tj in enumerate(ts):
        if cs is not None:
            period = state.period
            elapsed = (tj - state.last_time) / period if period > 0.0 else None
            result = tracker.update(cs[j], elapsed)
            if result.verdict in _REJECTED:
                _reject(ev, reasons, "e2e_errors", idx[j:j + 1], f"{name}: counter {result.verdict.value}")
                ev["input_counter"][idx[j]] += 1
                continue
            if result.lost:
                lost[idx[j]] += result.lost
        if state.frames and tj < state.last_time:
            _reject(ev, reasons, "invalid_frames", idx[j:j + 1], f"{name}: timestamp went back")
            continue
        accept(tj)
        accepted[j] = True
        periods.append(state.period)
    return accepted, np.asarray(periods, dtype=np.float64)


def _all_accepted(t: np.ndarray, counters: np.ndarray | None, state: InputState, lost: np.ndarray,
                  idx: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The common case over arrays: no counter 15, no repeated counter, time always moving on
    (then every frame is accepted). None otherwise. An input that has frames already (a
    chunk after others, offline/chunked.py) goes on from its state."""
    n = t.size
    if n and state.frames:
        return _carried_accepted(t, counters, state, lost, idx)
    if n == 0 or state.counter._last is not None:  # noqa: SLF001
        return None
    dt = np.diff(t)
    if (dt <= 0).any():
        return None
    delta = None
    if counters is not None:
        if (counters == COUNTER_INVALID).any():
            return None
        delta = np.diff(counters) % COUNTER_MODULO
        if (delta == 0).any():
            return None
    # InputState.accept's period after each frame (dt > 0 here), over the array
    found = span_periods(t)
    period = found.period
    if delta is not None:
        # CounterTracker.update: delta - 1 lost, plus whole laps of 15 when the time says so
        _count_lost(dt, period[:-1], delta, lost, idx[1:])
        state.counter._last = int(counters[-1])  # noqa: SLF001
    state.last_time, state.period, state.frames = float(t[-1]), float(period[-1]), n
    state.span_times.extend(t[found.anchor:].tolist())
    state.intervals, state.block_max, state.prior_max = found.intervals, found.block_max, found.prior_max
    return np.ones(n, dtype=bool), period


def _carried_accepted(t: np.ndarray, counters: np.ndarray | None, state: InputState, lost: np.ndarray,
                      idx: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`_all_accepted` for an input whose state has taken frames before these: the
    counter goes on from the tracker's last, the time from ``state.last_time`` and the period
    from its span and blocks (:func:`carried_periods`)."""
    tracker = state.counter
    dt = np.diff(np.concatenate(([state.last_time], t)))
    if (dt <= 0).any():
        return None
    delta = None
    if counters is not None:
        if tracker._last is None or (counters == COUNTER_INVALID).any():  # noqa: SLF001
            return None
        delta = np.diff(np.concatenate(([tracker._last], counters))) % COUNTER_MODULO  # noqa: SLF001
        if (delta == 0).any():
            return None
    found = carried_periods(t, state.frames, state.span_times, state.last_time, state.intervals,
                            state.block_max, state.prior_max)
    period = found.period
    if delta is not None:  # CounterTracker.update per frame, as _all_accepted's
        _count_lost(dt, np.concatenate(([state.period], period[:-1])), delta, lost, idx)
        tracker._last = int(counters[-1])  # noqa: SLF001
    state.last_time, state.period, state.frames = float(t[-1]), float(period[-1]), state.frames + t.size
    state.span_times.clear()
    state.span_times.extend(found.span_times)
    state.intervals, state.block_max, state.prior_max = found.intervals, found.block_max, found.prior_max
    return np.ones(t.size, dtype=bool), period


def _count_lost(dt: np.ndarray, before: np.ndarray, delta: np.ndarray, lost: np.ndarray, where: np.ndarray) -> None:
    """CounterTracker.update's lost frames over arrays: ``delta`` - 1, plus whole laps of 15
    when the time since the last frame (``dt``) over the period then (``before``) says so."""
    with np.errstate(invalid="ignore", divide="ignore"):
        elapsed = dt / before
    laps = (before > 0.0) & (elapsed > delta + COUNTER_MODULO / 2)
    if laps.any():
        extra = np.where(laps, COUNTER_MODULO * np.rint((elapsed - delta) / COUNTER_MODULO), 0).astype(np.int64)
        lost[where] += delta - 1 + extra
    elif (delta != 1).any():  # else no frame was lost
        lost[where] += delta - 1
