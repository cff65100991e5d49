"""Calibration logs as sample arrays: read with ``tiltcan.logs``, decoded with the wire codec.

A frame is used as the pipeline would use it: its shape, E2E CRC and values pass the
codec's checks, and its timestamp is after the previous one of the same sensor;
everything else is counted, never fatal (a log of nothing but garbage is refused by
the caller because it has no usable samples).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tiltcan.errors import FrameError, TiltcanError
from tiltcan.logs.formats import read_frames
from tiltcan.pipeline.inputs import INPUT_MESSAGE
from tiltcan.wire import Codec

Array = NDArray[np.float64]


class CalibrationError(TiltcanError):
    """The logs cannot identify the parameters (the message says which motion to record)."""


@dataclass(frozen=True, eq=False)
class Segment:
    """One log's samples, each sensor on its own clock (s, deg, deg/s, m/s^2)."""

    name: str
    sha256: str
    pendulum_t: Array
    pendulum: Array
    gyro_t: Array
    gyro: Array
    accel_t: Array
    accel_x: Array
    accel_y: Array
    pot_t: Array
    pot: Array
    frames: int = 0
    rejected: int = 0
    speed_t: Array = field(default_factory=lambda: np.zeros(0))  # VehicleSpeed, m/s (a vehicle's log)
    speed: Array = field(default_factory=lambda: np.zeros(0))

    @property
    def seconds(self) -> float:
        ts = [a for a in (self.pendulum_t, self.gyro_t, self.pot_t) if a.size]
        if not ts:
            return 0.0
        return float(max(a[-1] for a in ts) - min(a[0] for a in ts))


@dataclass
class _Columns:
    t: list[float] = field(default_factory=list)
    v: list[tuple[float, ...]] = field(default_factory=list)

    def add(self, t: float, values: tuple[float, ...]) -> bool:
        if self.t and not t > self.t[-1]:
            return False
        self.t.append(t)
        self.v.append(values)
        return True


_SIGNALS = {"pendulum": ("PendulumAngle",), "gyro": ("GyroRate",), "accel": ("AccelX", "AccelY"), "pot": ("PotAngle",),
            "speed": ("VehicleSpeed",)}


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_segment(path: Path | str, codec: Codec | None = None) -> Segment:
    """Every usable input sample of the log ``path``."""
    path = Path(path)
    codec = codec if codec is not None else Codec()
    # the inputs a fit uses; the others (VehicleSpeed, YawRate: a moving vehicle's bus always
    # carries them) are ignored like any frame of another ID
    ids = {codec.message(INPUT_MESSAGE[name]).frame_id: name for name in _SIGNALS}
    cols = {name: _Columns() for name in _SIGNALS}
    frames = rejected = 0
    for msg in read_frames(path):
        frames += 1
        name = ids.get(msg.arbitration_id)
        if name is None or msg.is_extended_id or not math.isfinite(msg.timestamp):
            continue
        try:
            decoded = codec.decode(msg)
        except FrameError:
            rejected += 1
            continue
        if decoded.crc_ok is False:
            rejected += 1
            continue
        values = tuple(float(decoded.values[s]) for s in _SIGNALS[name])
        if not all(math.isfinite(v) for v in values) or not cols[name].add(msg.timestamp, values):
            rejected += 1
    if frames == 0:
        raise CalibrationError(f"{path}: no CAN frames in it (empty, or not a {path.suffix} log)")

    def arr(name: str, i: int = 0) -> tuple[Array, Array]:
        c = cols[name]
        t = np.asarray(c.t, dtype=float)
        v = np.asarray([x[i] for x in c.v], dtype=float)
        return t, v

    pt, p = arr("pendulum")
    gt, g = arr("gyro")
    at, ax = arr("accel", 0)
    _, ay = arr("accel", 1)
    ot, o = arr("pot")
    st, sv = arr("speed")
    return Segment(path.name, sha256_of(path), pt, p, gt, g, at, ax, ay, ot, o, frames, rejected, st, sv)
