"""What a profile is fed each tick: the pipeline's outputs, no estimator state."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from tiltcan.wire.contract import TILT_STATUS

OK, DEGRADED, INVALID, INIT = (TILT_STATUS[n] for n in ("OK", "DEGRADED", "INVALID", "INIT"))


@dataclass(frozen=True)
class TiltView:
    """One tick's outputs as tiltcan's own frames carry them."""

    t: float  # the tick's due time, s
    angle: float  # TiltAngle, deg (nan unless OK or DEGRADED)
    rate: float  # TiltRate, deg/s (nan without the gyro)
    status: int  # TiltStatus
    missing: frozenset[str] = frozenset()  # inputs past their deadline (of those the estimators use)
    latency_s: float = math.nan  # age of the oldest needed input's newest frame at the tick

    @property
    def valid(self) -> bool:
        return self.status in (OK, DEGRADED) and math.isfinite(self.angle)


class MountControl:
    """The mounting offset (deg) the pipeline subtracts from TiltAngle: read and set (CANopen's set-zero)."""

    def __init__(self, get: Callable[[], float], set_: Callable[[float], None]) -> None:
        self.get, self.set = get, set_


def next_on_grid(anchor: float, period: float, t: float) -> float:
    """The first ``anchor + k * period`` (k whole) after ``t``: the profiles' cycles share the
    output schedule's grid (tiltcan.pipeline.schedule computes its due times the same way), so
    their frames go out in the same ticks, not in extra wake-ups a rounding error apart."""
    k = math.floor((t - anchor) / period + 1e-6) + 1
    return anchor + k * period
