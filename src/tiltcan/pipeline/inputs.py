"""The input store: the last sample of each sensor, its period and its deadline."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from tiltcan.pipeline.settings import InputSettings, InputsSettings
from tiltcan.wire.e2e import CounterTracker

# The pipeline's names for the sensors, and the input message each one sends.
INPUT_MESSAGE = {
    "pendulum": "PendulumAngle",
    "gyro": "GyroRate",
    "accel": "AccelXY",
    "pot": "PotAngle",
    "speed": "VehicleSpeed",  # optional: used only with estimation.turn.enabled
    "yaw": "YawRate",
}
DEADLINE_PERIODS = 3.0  # default deadline: 3 x the observed period
_PERIOD_SMOOTHING = 0.05  # weight of a new interval in the period estimate
_GAP_PERIODS = 10.0  # an interval this many periods long is an outage, not a period


@dataclass
class InputState:
    """What the store knows of one sensor."""

    name: str
    settings: InputSettings
    default_deadline: float
    counter: CounterTracker = field(default_factory=CounterTracker)
    last_time: float = math.nan
    period: float = math.nan
    frames: int = 0

    @property
    def seen(self) -> bool:
        return self.frames > 0

    def deadline(self) -> float:
        """Seconds without a frame after which this input is missing."""
        if self.settings.deadline_s > 0:
            return self.settings.deadline_s
        if math.isnan(self.period):
            return self.default_deadline
        return DEADLINE_PERIODS * self.period

    def accept(self, t: float) -> None:
        """Record a frame received at ``t`` that passed every check."""
        if self.seen:
            dt = t - self.last_time
            if math.isnan(self.period):
                self.period = dt if dt > 0 else math.nan
            elif 0 < dt < _GAP_PERIODS * self.period:
                self.period += _PERIOD_SMOOTHING * (dt - self.period)
        self.last_time = t
        self.frames += 1

    def missing(self, now: float, started: float) -> bool:
        """True while the input is past its deadline (or never came since ``started``)."""
        last = self.last_time if self.seen else started
        return now - last > self.deadline()


class InputStore:
    """Every sensor's state; deadlines drive the timeout flags and the status."""

    def __init__(self, settings: InputsSettings) -> None:
        self.inputs = {
            name: InputState(name, getattr(settings, name), settings.default_deadline_s)
            for name in INPUT_MESSAGE
        }

    def reconfigure(self, settings: InputsSettings) -> None:
        for name, state in self.inputs.items():
            state.settings = getattr(settings, name)
            state.default_deadline = settings.default_deadline_s

    def __getitem__(self, name: str) -> InputState:
        return self.inputs[name]

    def missing(self, now: float, started: float) -> frozenset[str]:
        return frozenset(n for n, s in self.inputs.items() if s.missing(now, started))
