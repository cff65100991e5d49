"""Score tiltcan's output frames against a reference tilt (simulation truth or PotAngle).

Output frames are decoded with the DBC and checked with E2E like any receiver would;
SNA values are gaps, not zeros. Errors are taken at each output frame's timestamp
against the reference interpolated there.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import can
import numpy as np
from numpy.typing import NDArray

from tiltcan.errors import FrameError, LogFormatError
from tiltcan.wire import Codec

Array = NDArray[np.float64]

# Angle signals of the outputs, in the order reports list them.
ANGLE_SIGNALS = ("TiltAngle", "TiltAccel", "TiltPendulum", "TiltAlg1", "TiltAlg2", "TiltAlg3", "TiltKalman")


@dataclass(frozen=True)
class Series:
    t: Array
    value: Array


@dataclass(frozen=True)
class Score:
    """Error of one signal against the reference, after the settling time."""

    signal: str
    rms: float
    max_abs: float
    mean: float
    samples: int
    coverage: float  # fraction of the scored span with a value (not SNA)


def decode_outputs(frames: Iterable[can.Message], codec: Codec | None = None,
                   signals: Iterable[str] | None = None) -> tuple[dict[str, Series], int]:
    """Every output signal (or those named in ``signals``) as a time series; returns (series,
    frames failing E2E, of every output message). Values are kept as 8-byte doubles
    (``array``), the frames' times once per message (its signals share them; a value that is
    not a number is nan), so an hour of outputs costs ~3 MB per 100 Hz signal."""
    codec = codec if codec is not None else Codec()
    wanted = frozenset(signals) if signals is not None else None
    per_message: dict[str, tuple[array, dict[str, array]]] = {}
    bad = 0
    nan = math.nan
    numeric: set[str] = set()
    for msg in frames:
        message = codec.message_by_id(msg.arbitration_id)
        if message is None or msg.is_extended_id or not message.senders or message.senders[0] != "TILTCAN":
            continue
        try:
            decoded = codec.decode(msg, check_values=False)
        except FrameError:
            bad += 1
            continue
        if decoded.crc_ok is False:
            bad += 1
            continue
        entry = per_message.get(message.name)
        if entry is None:
            names = [sig.name for sig in message.signals if wanted is None or sig.name in wanted]
            entry = per_message[message.name] = (array("d"), {name: array("d") for name in names})
        times, columns = entry
        if not columns:
            continue
        times.append(msg.timestamp)
        values = decoded.values
        for name, col in columns.items():
            value = values.get(name)
            if isinstance(value, (int, float)):
                col.append(float(value))
                numeric.add(name)
            else:
                col.append(nan)
    out = {}
    for times, columns in per_message.values():
        t = np.frombuffer(times, dtype=np.float64)
        for name, col in columns.items():
            if name in numeric:  # a signal of text values only (choices) has no series
                out[name] = Series(t, np.frombuffer(col, dtype=np.float64))
    return out, bad


def load_truth(path: Path | str) -> Series:
    """The true tilt from a simulator sidecar (``t``, ``theta_deg``)."""
    path = Path(path)
    try:
        with np.load(path) as data:
            return Series(np.asarray(data["t"], dtype=float), np.asarray(data["theta_deg"], dtype=float))
    except FileNotFoundError as exc:
        raise LogFormatError(f"truth file {path}: no such file") from exc
    except (OSError, ValueError, KeyError) as exc:
        raise LogFormatError(f"truth file {path}: not a tiltcan truth sidecar (.npz with t, theta_deg): {exc}") from exc


def pot_reference(frames: Iterable[can.Message], codec: Codec | None = None) -> Series:
    """PotAngle from an input log, as the reference (test rigs)."""
    codec = codec if codec is not None else Codec()
    pot_id = codec.message("PotAngle").frame_id
    ts, vs = array("d"), array("d")
    for msg in frames:
        if msg.arbitration_id != pot_id or msg.is_extended_id:
            continue
        try:
            decoded = codec.decode(msg)
        except FrameError:
            continue
        if decoded.crc_ok is not False:
            ts.append(msg.timestamp)
            vs.append(decoded.values["PotAngle"])
    if len(ts) < 2:
        raise LogFormatError("input log has no PotAngle frames to use as the reference")
    return Series(np.frombuffer(ts, dtype=np.float64), np.frombuffer(vs, dtype=np.float64))


def score(series: dict[str, Series], reference: Series, settle_s: float = 1.0,
          signals: Iterable[str] = ANGLE_SIGNALS) -> list[Score]:
    """RMS, max and mean error of each angle signal, ignoring the first ``settle_s``."""
    if len(reference.t) < 2:
        raise LogFormatError("reference has fewer than two samples")
    start = reference.t[0] + settle_s
    stop = reference.t[-1]
    scores = []
    for name in signals:
        s = series.get(name)
        if s is None:
            continue
        span = (s.t >= start) & (s.t <= stop)
        keep = span & np.isfinite(s.value)
        err = s.value[keep] - np.interp(s.t[keep], reference.t, reference.value)
        if err.size == 0:
            scores.append(Score(name, math.nan, math.nan, math.nan, 0, 0.0))
            continue
        scores.append(Score(
            name,
            float(np.sqrt(np.mean(err**2))),
            float(np.max(np.abs(err))),
            float(np.mean(err)),
            int(err.size),
            err.size / int(np.count_nonzero(span)),
        ))
    return scores
