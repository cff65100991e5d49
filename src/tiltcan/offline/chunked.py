"""The batch engine over a log in chunks: memory bounded whatever the log's length.

:func:`process_log_chunked` reads the log a chunk of frames at a time
(:mod:`tiltcan.offline.chunk_io`), runs each chunk through the same stages as
:func:`tiltcan.offline.engine.run_arrays` and appends its output frames. The output bytes
are those of the whole-log run and of ``--engine stream``; what crosses a chunk boundary:

* the input store and E2E checks: the plan's :class:`InputState` and counter trackers
  (the same objects carry on), and per input the last accepted frame's time and period
  (the deadlines of the next chunk's first ticks);
* the output schedule: its anchor (the first input frame's time) and the running maximum
  of the timestamps (a tick is due at the frame that first reaches its time);
* the estimators: one streaming :class:`EstimatorBank` fed every accepted sample in file
  order (exact by construction: the whole-log run's twins agree with it only to 1e-9 and
  fall back to it near rounding boundaries); turn compensation is the bank's own;
* the status (initialised yet), the counters' running sums, the asin flag latched since
  the last diagnostic frame, and each output message's alive counter.

Chunks cost what the streaming bank costs per sample (~5 us); the whole-log run stays the
engine for logs that fit in memory (:func:`tiltcan.offline.engine.process_log_batch`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Iterator

import numpy as np

from tiltcan.errors import LogFormatError
from tiltcan.estimation import EstimatorBank
from tiltcan.estimation.batch.adaptive import applies, run_kernel
from tiltcan.logs.report import ProcessReport
from tiltcan.offline.chunk_io import OutputAppender, iter_chunks
from tiltcan.offline.engine import _F, Outputs, _Context, _encode, _status, _sum_before, turn_codes
from tiltcan.offline.estimates import FIELDS, _Events
from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.inputs import run_inputs
from tiltcan.offline.plan import BatchPlan
from tiltcan.pipeline.inputs import DEADLINE_PERIODS, INPUT_MESSAGE
from tiltcan.offline.ticks import TickSchedule
from tiltcan.pipeline.turn import OFF
from tiltcan.wire.contract import TILT_STATUS

if TYPE_CHECKING:
    from tiltcan.config import Settings

CHUNK_FRAMES = 65_536  # frames per chunk: ~25 s of a 2,600 frames/s log, ~20 MB of arrays


class _Carry:
    """Everything else a chunk hands to the next (see the module's docstring)."""

    def __init__(self, plan: BatchPlan, settings: "Settings") -> None:
        self.bank = EstimatorBank(settings.estimation)
        self.vehicle = settings.estimation.turn.on
        e = settings.estimation
        # the adaptive primary through its compiled loop (not with the output FIR: it reads
        # every estimator at every sample)
        self.fast_adaptive = (run_kernel is not None and e.primary == "adaptive" and not e.output_filter.enabled
                              and applies(self.bank._adaptive))  # noqa: SLF001
        self.gap_s = e.gap_s
        self.last = {name: (math.nan, math.nan, False) for name in INPUT_MESSAGE}  # t, period, seen
        self.initialised = False
        self.totals: dict[str, int] = {}
        self.asin_total = 0
        self.asin_at_last_diag = 0
        self.counters = {s.name: 0 for s in plan.schedule.slots}
        self.reasons: dict[str, int] = {}
        self.started = 0.0


def _estimates(carry: _Carry, ev: _Events, fed_before: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bank fed this chunk's samples, read at each tick (estimates, asin flag, turn state
    (made, active, speed)); the samples after the last tick are fed too (the next chunk's).

    With the ``adaptive`` primary and its compiled loop (batch/adaptive.py), the bank runs
    without it and the loop is fed the samples the bank takes, as the bank would feed it
    (its turn inputs read from the bank's compensator after each pendulum sample); the
    AdaptiveTilt object itself carries its state to the next chunk."""
    bank = carry.bank
    est = bank._adaptive if carry.fast_adaptive else None  # noqa: SLF001
    if est is not None:
        bank._run_adaptive = False  # noqa: SLF001 - the compiled loop below feeds it instead
    kinds, ts, va, vb = ev.kind.tolist(), ev.merged(0).tolist(), ev.merged(1).tolist(), ev.merged(2).tolist()
    on = (bank.on_pendulum, bank.on_gyro, None, bank.on_speed, bank.on_yaw)
    on_a = bank.on_accel
    estimates, take = bank.estimates, bank.take_asin_saturated
    out, flags, turn, reads = [], [], [], []
    rec: list[tuple[float, float, float, float, float, float]] = []  # the adaptive loop's samples
    push = rec.append
    use_accel = est is not None and est.uses_accel
    pch, gch = bank._pch, bank._gch  # noqa: SLF001 - whether the bank took a sample
    e = 0
    for stop in fed_before.tolist() + [len(kinds)]:
        while e < stop:
            k, t = kinds[e], ts[e]
            if k == 2:
                on_a(t, va[e], vb[e])
                if use_accel and bank._accel_t == t:  # noqa: SLF001
                    push((2, t, va[e], vb[e], 1.0, 0.0))
            else:
                on[k](t, va[e])  # type: ignore[misc]
                if est is not None:
                    if k == 1:
                        if gch.t == t:
                            push((1, t, va[e], 0.0, 1.0, 0.0))
                    elif k == 0 and pch.t == t:
                        tc = bank.turn
                        push((0, t, va[e], 0.0, 1.0, 0.0) if tc is None else
                             (0, t, va[e], tc.beta_rad, tc.stiffness, tc.beta_lp))
            e += 1
        if len(out) < fed_before.size:
            out.append(estimates())
            flags.append(take())
            reads.append(len(rec))
            tc = bank.turn
            turn.append((tc is not None, tc is not None and tc.active, tc.speed if tc is not None else math.nan))
    if est is not None:
        values = np.empty(len(reads) + 1)
        cols = np.array(rec, dtype=np.float64).reshape(len(rec), 6).T
        run_kernel(est, cols[0].astype(np.int8), *(np.ascontiguousarray(c) for c in cols[1:]),
                   np.asarray(reads + [len(rec)], dtype=np.int64), carry.gap_s, values)
    est_arr = np.array(out, dtype=np.float64).reshape(len(out), len(FIELDS))
    if est is not None and len(out):
        est_arr[:, _ADAPTIVE] = values[:-1] - bank._mount if bank._mount else values[:-1]  # noqa: SLF001 - estimates()
    return est_arr, np.array(flags, dtype=bool), np.array(turn, dtype=np.float64).reshape(len(turn), 3)


_ADAPTIVE = FIELDS.index("adaptive")


def run_chunk(fa: FrameArrays, plan: BatchPlan, ticks: TickSchedule, carry: _Carry, settings: "Settings",
              last: bool = False) -> Outputs:
    """One chunk's output frames (engine.run_arrays with the state carried in ``ticks`` and
    ``carry``); ``last``: it ends the log (the ticks due up to its last timestamp are flushed)."""
    inputs = run_inputs(fa, plan)
    for k, v in inputs.reasons.items():
        carry.reasons[k] = carry.reasons.get(k, 0) + v
    begin = 0
    if ticks.t0 is None and inputs.start is not None:
        ticks.t0 = carry.started = float(fa.t[inputs.start])
        begin = inputs.start + 1
    tick_t, fed, rows = ticks.take(fa.t, begin, flush=float(fa.t[-1]) if last and len(fa) else None)
    ticks.offset += len(fa)
    n = tick_t.size
    ev = _Events(inputs.streams, vehicle=carry.vehicle)
    est, asin, turn = _estimates(carry, ev, np.searchsorted(ev.index, fed, side="left"))
    missing, seen = {}, {}
    for name in INPUT_MESSAGE:
        stream, state = inputs.streams[name], plan.inputs[name]
        last_t, last_p, was_seen = carry.last[name]
        k = np.searchsorted(stream.index, fed, side="left") - 1
        here = k >= 0
        kk = np.maximum(k, 0)
        fallback_t = last_t if was_seen else carry.started
        seen[name] = here | was_seen
        last = np.where(here, stream.t[kk] if stream.t.size else fallback_t, fallback_t)
        period = np.where(here, stream.period[kk] if stream.period.size else last_p, last_p if was_seen else np.nan)
        if state.settings.deadline_s > 0:
            deadline = np.full(n, state.settings.deadline_s)
        else:
            deadline = np.where(np.isnan(period), state.default_deadline, DEADLINE_PERIODS * period)
        missing[name] = tick_t - last > deadline
        if stream.t.size:
            carry.last[name] = (float(stream.t[-1]), float(stream.period[-1]), True)
    primary = est[:, _F[settings.estimation.primary]] if n else np.zeros(0)
    code, degraded = _turn_codes(settings, turn, missing)
    status = _status(plan, primary, missing, seen, n, degraded, carry.initialised)
    if n:
        carry.initialised = bool(status[-1] != TILT_STATUS["INIT"])
    cum = {}
    for key, v in inputs.events.items():
        cum[key] = carry.totals.get(key, 0) + _sum_before(v, fed)
        carry.totals[key] = carry.totals.get(key, 0) + int(v.sum())
    ctx = _Context(plan, est, status, primary, missing, seen, cum, asin, code)
    local = rows.copy()
    local[:, 0] -= ticks.n_ticks - n
    latch = _latch(carry, plan, local, asin)
    return _encode(plan, tick_t, local, ctx, counters=carry.counters, latch=latch)


def _turn_codes(settings: "Settings", turn: np.ndarray, missing: dict) -> tuple[np.ndarray, np.ndarray]:
    """engine.turn_codes from the bank's compensator as each tick saw it (made, active, speed)."""
    n = turn.shape[0]
    if not settings.estimation.turn.on or not n:
        return np.full(n, OFF, dtype=np.int64), np.zeros(n, dtype=bool)
    return turn_codes(settings.estimation.turn.moving_speed, turn[:, 0] > 0, turn[:, 1] > 0, turn[:, 2], missing)


def _latch(carry: _Carry, plan: BatchPlan, rows: np.ndarray, asin: np.ndarray) -> np.ndarray:
    """engine._diag_latch with the flags counted before this chunk and at its last diag frame."""
    names = [s.name for s in plan.schedule.slots]
    upto = carry.asin_total + np.cumsum(asin)
    is_diag = np.array([name.startswith("TiltDiag") for name in names], dtype=bool)[rows[:, 1]] if rows.size \
        else np.zeros(0, dtype=bool)
    diag_rows = np.flatnonzero(is_diag)
    latch = np.zeros(rows.shape[0], dtype=bool)
    if diag_rows.size:
        at = upto[rows[diag_rows, 0]]
        before = np.concatenate(([carry.asin_at_last_diag], at[:-1]))
        latch[diag_rows] = at - before > 0
        carry.asin_at_last_diag = int(at[-1])
    carry.asin_total += int(asin.sum())
    return latch


def process_log_chunked(source: Path | str, target: Path | str, settings: "Settings",
                        chunk_frames: int = CHUNK_FRAMES) -> ProcessReport:
    """:func:`tiltcan.logs.process_log` a chunk at a time: the same output bytes and report."""
    if chunk_frames < 1:
        raise LogFormatError(f"chunk size {chunk_frames}: must be at least one frame")
    writer = OutputAppender(target)
    plan = BatchPlan(settings)
    ticks, carry = TickSchedule(plan), _Carry(plan, settings)
    frames_in = frames_out = 0
    first_time = last_time = math.nan
    channel: object = None
    try:
        for fa, last in _with_last(iter_chunks(source, chunk_frames)):
            if not frames_in:
                channel, first_time = fa.first_channel, float(fa.t[0])
            try:
                out = run_chunk(fa, plan, ticks, carry, settings, last)
            except LogFormatError as exc:
                raise LogFormatError(f"input log {source}: {exc}") from exc
            writer.append(out, channel)
            frames_in += len(fa)
            frames_out += int(out.t.size)
            last_time = float(fa.t[-1])
    finally:
        writer.close(channel)
    if not frames_in:
        raise LogFormatError(f"input log {source}: no CAN frames in it (empty, or not a {Path(source).suffix} log)")
    report = ProcessReport(frames_in=frames_in, frames_out=frames_out)
    report.first_time, report.last_time = first_time, last_time
    counters = plan.counters
    for key, v in carry.totals.items():
        setattr(counters, key, v)
    counters.frames_in, counters.frames_out = frames_in, frames_out
    report.counters = counters.as_dict()
    reasons = dict(carry.reasons)
    turn = carry.bank.turn
    if turn is not None:
        reasons.update({f"turn compensation: {k}": n for k, n in turn.counts.items() if n})
    report.reasons = dict(sorted(reasons.items()))
    return report


def _with_last(chunks: Iterator[FrameArrays]) -> Iterator[tuple[FrameArrays, bool]]:
    """Each chunk, and whether it is the log's last (one chunk read ahead)."""
    held = next(chunks, None)
    while held is not None:
        following = next(chunks, None)
        yield held, following is None
        held = following


def run_chunks(chunks: Iterable[FrameArrays], settings: "Settings") -> Outputs:
    """The output frames of ``chunks`` (one log cut anywhere), joined: what
    :func:`process_log_chunked` writes, in memory (tests place the boundaries with it)."""
    plan = BatchPlan(settings)
    ticks, carry = TickSchedule(plan), _Carry(plan, settings)
    outs = [run_chunk(fa, plan, ticks, carry, settings, last) for fa, last in _with_last(iter(chunks))]
    if not outs:
        return Outputs(np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 8), dtype=np.uint8))
    return Outputs(np.concatenate([o.t for o in outs]), np.concatenate([o.fid for o in outs]),
                   np.concatenate([o.data for o in outs]))


def cut(fa: FrameArrays, at: Iterable[int]) -> Iterator[FrameArrays]:
    """``fa`` cut before each position of ``at``."""
    edges = [0, *sorted(set(int(a) for a in at if 0 < a < len(fa))), len(fa)]
    for a, b in zip(edges[:-1], edges[1:]):
        yield fa.rows(a, b)
