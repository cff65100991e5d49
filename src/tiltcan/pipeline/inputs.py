"""The input store: the last sample of each sensor, its period and its deadline."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from tiltcan.pipeline.settings import InputSettings, InputsSettings
from tiltcan.wire.counter import CounterTracker

# The pipeline's names for the sensors, and the input message each one sends.
INPUT_MESSAGE = {
    "pendulum": "PendulumAngle",
    "gyro": "GyroRate",
    "accel": "AccelXY",
    "pot": "PotAngle",
    "speed": "VehicleSpeed",  # optional: used only with estimation.turn.enabled
    "yaw": "YawRate",
}


def own_checks(settings: InputSettings) -> tuple[bool, bool]:
    """(check the E2E CRC, check the alive counter) of a role read from tiltcan's own frame."""
    check = settings.check
    if check == "auto":
        return settings.e2e, settings.e2e
    return check == "e2e", check in ("e2e", "counter")


DEADLINE_PERIODS = 3.0  # default deadline: 3 x the observed period
# The period is measured over a span of frames, not smoothed interval by interval: a frame's
# span is the time back to the frame SPAN_FRAMES before it (or to the first frame after the
# last break), over the frames between. Receive delays are transient (the sender keeps its
# schedule), so a span is off only by its two end frames' delays / SPAN_FRAMES, whatever came
# between: a catch-up burst cannot walk it down, as it walked a smoothed estimate (each
# bunched interval -1 %: a deadline of 4.4 ms for a 2 ms sensor, INVALID at normal 5 ms gaps,
# seen in the UML guest). The span breaks (restarts at the frame) after an interval of
# _GAP_PERIODS times the shorter of the two before it: an outage, or the end of a burst, so
# a span never starts inside a burst. The period is the longest span of this block of
# HOLD_FRAMES frames and of the block before: the spans within a burst (microseconds) are
# outvoted by those before it, for bursts of up to HOLD_FRAMES - 2 frames. A sender that slows
# down is followed within SPAN_FRAMES frames; one that speeds up within 2 x HOLD_FRAMES +
# SPAN_FRAMES, the deadline erring long meanwhile.
_GAP_PERIODS = 10.0
SPAN_FRAMES = 16
HOLD_FRAMES = 64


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
    # the span: times of the last SPAN_FRAMES + 1 frames since the last break
    span_times: deque = field(default_factory=lambda: deque(maxlen=SPAN_FRAMES + 1))
    intervals: tuple[float, float] = (math.inf, math.inf)  # the last two, newest first
    block_max: float = -math.inf   # longest span of this block of HOLD_FRAMES frames
    prior_max: float = -math.inf   # ... and of the block before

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
        """Record a frame received at ``t`` that passed every check (``t`` >= the last one's)."""
        times = self.span_times
        if self.frames:
            dt = t - self.last_time
            last, before = self.intervals
            if dt >= _GAP_PERIODS * (last if last < before else before):
                times.clear()  # an outage or the end of a burst: the span restarts here
            self.intervals = (dt, last)
        if not self.frames % HOLD_FRAMES:
            self.prior_max, self.block_max = self.block_max, -math.inf
        times.append(t)
        if len(times) > 1:
            span = (t - times[0]) / (len(times) - 1)
            if span > self.block_max:
                self.block_max = span
        longest = self.block_max if self.block_max > self.prior_max else self.prior_max
        self.period = longest if longest > 0.0 else math.nan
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
