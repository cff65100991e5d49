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
# Each interval moves the period estimate as if it were within [0.8, 1.25] periods: a burst
# (a sender or a receiver catching up after a stall: 50 frames microseconds apart) would
# otherwise pull the period to nearly 0, after which every normal interval looked like an
# outage (more than 10 periods), so the estimate stayed there: a deadline of microseconds
# (INVALID while the sensor streamed) and thousands of "lost" frames per second (seen in
# the UML guest under load). A real change of rate is still followed, by up to 1.25 % per frame.
_STEP_MIN, _STEP_MAX = 0.8, 1.25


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
            period = self.period
            if math.isnan(period):
                self.period = dt if dt > 0 else math.nan
            elif 0 <= dt < _GAP_PERIODS * period:
                step = min(max(dt, _STEP_MIN * period), _STEP_MAX * period)
                self.period = period + _PERIOD_SMOOTHING * (step - period)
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
