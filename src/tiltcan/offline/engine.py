"""The batch engine: a whole log through the pipeline's semantics, as arrays.

Equivalent to ``run_frames(Pipeline(settings), read_frames(log))``: the ticks are
the schedule's due times, each taken just before the first frame at or after it
(or at the final flush); the state a tick sees is that of the frames before it.
The configuration comes from a :class:`BatchPlan` (the pipeline's rules over the DBC's
generated table), so a run imports neither cantools nor python-can.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from tiltcan.errors import LogFormatError
from tiltcan.logs.report import ProcessReport
from tiltcan.offline.estimates import FIELDS, sample_estimates
from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.inputs import InputResult, run_inputs
from tiltcan.offline.readers import read_arrays
from tiltcan.offline.plan import BatchPlan
from tiltcan.offline.ticks import TickSchedule, TooManyOutputs
from tiltcan.offline.turn import TurnTrace, turn_pass
from tiltcan.pipeline.turn import ACTIVE, NO_INPUTS, OFF
from tiltcan.offline.wirevec import MessageLayout, clamp, crc8
from tiltcan.pipeline.inputs import DEADLINE_PERIODS, INPUT_MESSAGE
from tiltcan.pipeline.tables import ALGORITHM_SIGNALS
from tiltcan.wire.contract import TILT_STATUS

if TYPE_CHECKING:
    from tiltcan.config import Settings

_F = {name: i for i, name in enumerate(FIELDS)}
_COUNTER_MODULO = 15


@dataclass
class Outputs:
    """Output frames in write order."""

    t: np.ndarray
    fid: np.ndarray
    data: np.ndarray  # uint8 [N, 8]


def ticks(pipe: BatchPlan, fa: FrameArrays, start: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tick time, frames fed before it) per tick, and per output row (tick, slot), in order."""
    schedule = TickSchedule(pipe)
    if start is not None:
        schedule.t0 = float(fa.t[start])
    return schedule.take(fa.t, start + 1 if start is not None else len(fa), flush=float(fa.t[-1]) if len(fa) else None)


def _at(stream_index: np.ndarray, fed: np.ndarray) -> np.ndarray:
    """Per tick, the position of the stream's last accepted frame before it (-1: none)."""
    return np.searchsorted(stream_index, fed, side="left") - 1


def run_arrays(fa: FrameArrays, settings: "Settings", pipe: BatchPlan | None = None,
               estimators: str = "auto") -> tuple[Outputs, InputResult]:
    """The output frames of ``fa``; ``estimators``: auto | twins | replay (see offline.estimates)."""
    pipe = pipe if pipe is not None else BatchPlan(settings)
    inputs = run_inputs(fa, pipe)
    tick_t, fed, rows = ticks(pipe, fa, inputs.start)
    n_ticks = tick_t.size
    turn = turn_pass(settings.estimation, inputs.streams, int(fed[-1]) if n_ticks else 0)
    est, asin, used = sample_estimates(settings.estimation, inputs.streams, fed, estimators, turn)
    inputs.estimators = used
    started = float(fa.t[inputs.start]) if inputs.start is not None else 0.0
    missing, seen = {}, {}
    for name in INPUT_MESSAGE:
        stream, state = inputs.streams[name], pipe.inputs[name]
        k = _at(stream.index, fed)
        seen[name] = k >= 0
        kk = np.maximum(k, 0)
        last = np.where(seen[name], stream.t[kk] if stream.t.size else started, started)
        period = np.where(seen[name], stream.period[kk] if stream.period.size else np.nan, np.nan)
        if state.settings.deadline_s > 0:
            deadline = np.full(n_ticks, state.settings.deadline_s)
        else:
            deadline = np.where(np.isnan(period), state.default_deadline, DEADLINE_PERIODS * period)
        missing[name] = tick_t - last > deadline
    primary = est[:, _F[settings.estimation.primary]] if n_ticks else np.zeros(0)
    turn_code, turn_degraded = _turn_state(settings.estimation.turn.moving_speed, turn, fed, missing)
    if turn is not None:  # the pipeline's report: implausible samples by kind, as at the last tick
        inputs.reasons.update({f"turn compensation: {k}": n for k, n in turn.counts.items() if n})
    status = _status(pipe, primary, missing, seen, n_ticks, turn_degraded)
    cum = {k: _sum_before(v, fed) for k, v in inputs.events.items()}
    ctx = _Context(pipe, est, status, primary, missing, seen, cum, asin, turn_code)
    return _encode(pipe, tick_t, rows, ctx), inputs


def _sum_before(v: np.ndarray, fed: np.ndarray) -> np.ndarray:
    """Per tick, the sum of ``v`` over the frames fed before it (``v[:fed].sum()``), over the
    nonzero entries only: most counters are zero at almost every frame."""
    nz = np.flatnonzero(v)
    return np.concatenate(([0], np.cumsum(v[nz])))[np.searchsorted(nz, fed, side="left")]


def _turn_state(moving_speed: float, turn: TurnTrace | None, fed: np.ndarray,
                missing: dict) -> tuple[np.ndarray, np.ndarray]:
    """pipeline.turn.turn_state per tick: (DiagTurnCompensation, TiltStatus must say DEGRADED)."""
    if turn is None:
        return np.full(fed.size, OFF, dtype=np.int64), np.zeros(fed.size, dtype=bool)
    return turn_codes(moving_speed, *turn.after(fed), missing)


def turn_codes(moving_speed: float, made: np.ndarray, active: np.ndarray, speed: np.ndarray,
               missing: dict) -> tuple[np.ndarray, np.ndarray]:
    """pipeline.turn.turn_state per tick from the compensator's state at each (made yet,
    active, last speed): (DiagTurnCompensation, TiltStatus must say DEGRADED)."""
    on = active & ~missing["speed"] & ~missing["yaw"]
    code = np.where(~made, OFF, np.where(on, ACTIVE, NO_INPUTS))
    with np.errstate(invalid="ignore"):
        moving = ~(speed <= moving_speed)  # never seen (nan): it may be moving
    return code, made & ~on & moving


def _status(pipe: BatchPlan, primary: np.ndarray, missing: dict, seen: dict, n: int,
            turn_degraded: np.ndarray, initialised_before: bool = False) -> np.ndarray:
    """Pipeline._update_status per tick: INIT until the needed inputs came and the primary is
    finite (``initialised_before``: at an earlier tick), then INVALID / DEGRADED / OK."""
    needed, optional = pipe.needed, pipe.optional
    finite = np.isfinite(primary)
    ready = finite.copy()
    for name in needed:
        ready &= seen[name]
    initialised = (np.cumsum(ready) > 0) | initialised_before
    lacks_needed = np.zeros(n, dtype=bool)
    for name in needed:
        lacks_needed |= missing[name]
    lacks_optional = np.zeros(n, dtype=bool)
    for name in optional:
        lacks_optional |= missing[name]
    status = np.where(lacks_needed | ~finite, TILT_STATUS["INVALID"],
                      np.where(lacks_optional | turn_degraded, TILT_STATUS["DEGRADED"], TILT_STATUS["OK"]))
    return np.where(initialised, status, TILT_STATUS["INIT"])


@dataclass
class _Context:
    pipe: BatchPlan
    est: np.ndarray
    status: np.ndarray
    primary: np.ndarray
    missing: dict
    seen: dict
    cum: dict
    asin: np.ndarray
    turn: np.ndarray  # DiagTurnCompensation per tick


def _signals(name: str, j: np.ndarray, diag_asin: np.ndarray | None, ctx: _Context) -> dict[str, np.ndarray]:
    """The builders of Pipeline, per tick index ``j`` of each row of message ``name``."""
    est, miss = ctx.est, ctx.missing
    if name == "TiltEstimate":
        ok = (ctx.status[j] == TILT_STATUS["OK"]) | (ctx.status[j] == TILT_STATUS["DEGRADED"])
        gyro_ok = ~miss["gyro"][j] & ctx.seen["gyro"][j]
        return {"TiltStatus": ctx.status[j].astype(np.float64),
                "TiltAngle": np.where(ok, ctx.primary[j], np.nan),
                "TiltRate": np.where(gyro_ok, est[j, _F["rate"]], np.nan)}
    if name.startswith("TiltAlgorithms"):
        out = {}
        for signal in ctx.pipe.message(name).signals:
            estimator = ALGORITHM_SIGNALS.get(signal.name)
            if estimator is None:
                continue
            gone = np.zeros(j.size, dtype=bool)
            for needed in ctx.pipe.requires[estimator]:
                gone |= miss[needed][j]
            out[signal.name] = np.where(gone, np.nan, est[j, _F[estimator]])
        return out
    if name.startswith("TiltDiag"):
        c = ctx.cum
        zero = np.zeros(j.size)
        return {
            "DiagPendulumTimeout": miss["pendulum"][j].astype(np.float64),
            "DiagGyroTimeout": miss["gyro"][j].astype(np.float64),
            "DiagAccelTimeout": miss["accel"][j].astype(np.float64),
            "DiagAsinSaturated": diag_asin.astype(np.float64),  # type: ignore[union-attr]
            "DiagE2EErrors": np.minimum(c["e2e_errors"][j], 0xFFFF).astype(np.float64),
            "DiagFramesLost": np.minimum(c["frames_lost"][j], 0xFFFF).astype(np.float64),
            "DiagLoopOverrun": zero,
            "DiagPotTimeout": (ctx.seen["pot"][j] & miss["pot"][j]).astype(np.float64),
            "DiagGyroBias": est[j, _F["gyro_bias"]],
            "DiagTurnCompensation": ctx.turn[j].astype(np.float64),
            "DiagInvalidFrames": np.minimum(c["invalid_frames"][j], 0xFFFF).astype(np.float64),
            "DiagBusErrors": np.minimum(c["bus_errors"][j], 0xFF).astype(np.float64),
            "DiagTxDropped": zero,
            # TiltDiagC: a log is never shed, and the load figures are the live loop's (SNA here)
            "DiagShedding": zero,
            "DiagFramesShed": zero,
            "DiagFramesInRate": np.full(j.size, np.nan),
            "DiagCpuLoad": np.full(j.size, np.nan),
            "DiagTickLateP99": np.full(j.size, np.nan),
            "DiagSpeedTimeout": (ctx.seen["speed"][j] & miss["speed"][j]).astype(np.float64),
            "DiagYawTimeout": (ctx.seen["yaw"][j] & miss["yaw"][j]).astype(np.float64),
            "DiagInputChecksum": np.minimum(c["input_checksum"][j], 0xFFFF).astype(np.float64),
            "DiagInputCounter": np.minimum(c["input_counter"][j], 0xFFFF).astype(np.float64),
            "DiagInputQuality": np.minimum(c["input_quality"][j], 0xFFFF).astype(np.float64),
        }
    if name.startswith("TiltParams"):
        return {"ParamK": est[j, _F["k"]], "ParamL": est[j, _F["l"]], "ParamM": est[j, _F["m"]],
                "ParamN": est[j, _F["n"]], "SupervisionCost": est[j, _F["supervision_cost"]],
                "SupervisionUpdates": est[j, _F["supervision_updates"]]}
    raise LogFormatError(f"batch engine: no content defined for output {name}")



def _diag_latch(rows: np.ndarray, names: list[str], asin: np.ndarray) -> np.ndarray:
    """DiagAsinSaturated per row: the ticks' flags latched since the previous diag frame
    (each diag frame built takes and clears the latch)."""
    flags_upto = np.cumsum(asin)  # flags taken at ticks 0..j
    is_diag = np.array([name.startswith("TiltDiag") for name in names], dtype=bool)[rows[:, 1]]  # per slot, then row
    diag_rows = np.flatnonzero(is_diag)
    at = flags_upto[rows[diag_rows, 0]] if diag_rows.size else np.zeros(0, dtype=np.int64)
    before = np.concatenate(([0], at[:-1]))
    latch = np.zeros(rows.shape[0], dtype=bool)
    latch[diag_rows] = at - before > 0
    return latch


def _encode(pipe: BatchPlan, tick_t: np.ndarray, rows: np.ndarray, ctx: _Context,
            counters: dict[str, int] | None = None, latch: np.ndarray | None = None) -> Outputs:
    """The rows' frames. ``counters``: each message's alive counter so far (a chunked run's,
    advanced here); ``latch``: DiagAsinSaturated per row when the caller latched it."""
    names = [s.name for s in pipe.schedule.slots]
    n = rows.shape[0]
    data = np.zeros((n, 8), dtype=np.uint8)
    fid = np.zeros(n, dtype=np.int64)
    if latch is None:
        latch = _diag_latch(rows, names, ctx.asin) if n else np.zeros(0, dtype=bool)
    for s, name in enumerate(names):
        sel = np.flatnonzero(rows[:, 1] == s)
        if not sel.size:
            continue
        j = rows[sel, 0]
        message = pipe.message(name)
        crc_name, counter_name = message.e2e_names()
        clamps = pipe.clamps(message)
        signals = _signals(name, j, latch[sel], ctx)
        values, sna = {}, {}
        for sig, lo, hi, has_sna in clamps:
            if sig in signals:
                values[sig], mask = clamp(signals[sig], lo, hi, has_sna)
                if mask is not None:
                    sna[sig] = mask
        sent = counters.get(name, 0) if counters is not None else 0
        if counters is not None:
            counters[name] = sent + sel.size
        if counter_name is not None:
            values[counter_name] = ((sent + np.arange(sel.size)) % _COUNTER_MODULO).astype(np.float64)
        if crc_name is not None:
            values[crc_name] = np.zeros(sel.size)
        payload = MessageLayout(message).encode(values, sna)
        if crc_name is not None:
            payload[:, 0] = crc8(message.frame_id, payload)
        data[sel] = payload
        fid[sel] = message.frame_id
    return Outputs(tick_t[rows[:, 0]] if n else np.zeros(0), fid, data)


STAGES = 3  # read, run, write: what ``progress`` counts


def batch_models(settings: "Settings") -> bool:
    """True when the batch path models everything ``settings`` switch on.

    Live supervision (it changes the parameters mid-log) is not in the batch twins: with it
    on, the batch engine runs the streaming pipeline instead, so the bytes stay the same.
    (The ``adaptive`` primary is: its twin runs the streaming estimator object,
    estimation/batch/adaptive.py; so is turn compensation: tiltcan.offline.turn.)
    Nor are the J1939 and CANopen output profiles (their nodes answer the log's requests
    frame by frame) or a tiltcan profile switched off: the streaming pipeline runs them."""
    from tiltcan.estimation.batch import ANGLES

    e, p = settings.estimation, settings.profiles
    if p.j1939.enabled or p.canopen.enabled or not p.tiltcan:
        return False
    if e.turn.on and e.mounting.active:  # the mounting stage (estimation/mounting.py) has no batch twin
        return False
    return not settings.supervision.enabled and e.primary in ANGLES


# Bytes per frame of each text format, at least (candump -L text of 8-byte frames: ~40):
# a log estimated above WHOLE_LOG_FRAMES runs in chunks. BLF says how many objects it holds.
_MIN_BYTES_PER_FRAME = {".log": 36, ".asc": 40, ".csv": 36, ".trc": 40}
WHOLE_LOG_FRAMES = 1_000_000  # ~6.4 min at 2,600 frames/s; the whole-log run's peak RSS ~0.5 GB there


def estimated_frames(path: Path) -> int:
    """About how many frames the log at ``path`` holds (its size; a BLF's header count)."""
    size = path.stat().st_size
    if path.suffix.lower() == ".blf":
        from tiltcan.offline.blf import header_objects

        counted = header_objects(path)
        return counted if counted is not None else size // 4  # no header count: deflated ~4 bytes a frame at best
    return size // _MIN_BYTES_PER_FRAME.get(path.suffix.lower(), 36)


def runs_in_chunks(source: Path | str, chunk_frames: int | None = None) -> bool:
    """True when ``source`` goes through the chunked engine: asked for (``chunk_frames``), or
    a file that may hold more than :data:`WHOLE_LOG_FRAMES` frames."""
    if chunk_frames is not None:
        return True
    try:
        return estimated_frames(Path(source)) > WHOLE_LOG_FRAMES
    except OSError:
        return False  # the reader reports it


def process_log_batch(source: Path | str, target: Path | str, settings: "Settings",
                      progress: Callable[[int], None] | None = None,
                      chunk_frames: int | None = None) -> ProcessReport:
    """:func:`tiltcan.logs.process_log`, as arrays; the same output bytes and report.
    ``progress(1)`` is called after each of the :data:`STAGES` stages. Where the batch
    path does not model the settings (:func:`batch_models`), the streaming pipeline runs.
    Long logs (:func:`runs_in_chunks`) go through :mod:`tiltcan.offline.chunked` in chunks
    of ``chunk_frames`` (default ``CHUNK_FRAMES``): memory bounded, the same bytes."""
    if not batch_models(settings):
        from tiltcan.logs import process_log

        return process_log(source, target, settings)
    step = progress if progress is not None else (lambda n: None)
    if runs_in_chunks(source, chunk_frames):
        from tiltcan.offline.chunked import CHUNK_FRAMES, process_log_chunked

        report = process_log_chunked(source, target, settings, chunk_frames or CHUNK_FRAMES)
        step(STAGES)
        return report
    from tiltcan.offline.writers import OutputWriter

    writer = OutputWriter(target)  # checks the output folder before reading, as the stream does
    fa = read_arrays(source)
    step(1)
    if len(fa) == 0:
        writer.write(Outputs(np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 8), np.uint8)), None)
        raise LogFormatError(f"input log {source}: no CAN frames in it (empty, or not a {Path(source).suffix} log)")
    pipe = BatchPlan(settings)
    try:
        out, inputs = run_arrays(fa, settings, pipe)
    except TooManyOutputs as exc:
        raise LogFormatError(f"input log {source}: {exc}") from exc
    step(1)
    writer.write(out, fa.first_channel)
    step(1)
    report = ProcessReport(frames_in=len(fa), frames_out=int(out.t.size))
    finite = fa.t
    report.first_time, report.last_time = float(finite[0]), float(finite[-1])
    counters = pipe.counters
    for key, v in inputs.events.items():
        setattr(counters, key, int(v.sum()))
    counters.frames_in = len(fa)
    counters.frames_out = int(out.t.size)
    report.counters = counters.as_dict()
    report.reasons = dict(sorted(inputs.reasons.items()))
    return report
