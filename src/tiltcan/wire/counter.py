"""The E2E Profile 1 alive counter: the low nibble of byte 1 runs 0..14 (15 is never sent).

The bookkeeping on its own, without the CRC (:mod:`tiltcan.wire.e2e` and the
``autosar-e2e`` package): the batch engine judges counters and checks CRCs with
numpy, so ``tiltcan process`` imports only this.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

COUNTER_MODULO = 15  # counter runs 0..14
COUNTER_INVALID = 15


def next_counter(counter: int) -> int:
    """0, 1, ..., 14, 0, ..."""
    return (counter + 1) % COUNTER_MODULO


class CounterVerdict(enum.Enum):
    OK = "ok"                  # +1, or the first frame
    REPEATED = "repeated"      # same counter again: stale data, rejected
    JUMP = "jump"              # frames lost in between; data is fresh and used
    INVALID = "invalid"        # 15 is never sent: rejected


@dataclass(frozen=True, slots=True)
class CounterResult:
    verdict: CounterVerdict
    lost: int = 0


_OK = CounterResult(CounterVerdict.OK)
_REPEATED = CounterResult(CounterVerdict.REPEATED)
_INVALID = CounterResult(CounterVerdict.INVALID)


class CounterTracker:
    """Follows one message's alive counter and counts the frames missing between two.

    A counter gap only says how many frames were lost modulo 15; when the caller
    knows the time since the last frame and the message's period, whole laps of
    15 are added back, so a sensor silent for a second is counted honestly.
    """

    __slots__ = ("_last",)

    def __init__(self) -> None:
        self._last: int | None = None

    def reset(self) -> None:
        """Forget the last counter (the next frame is taken as a first frame)."""
        self._last = None

    def update(self, counter: int, frames_elapsed: float | None = None) -> CounterResult:
        """Judge ``counter``; ``frames_elapsed`` = time gap / period when known."""
        if counter == COUNTER_INVALID:
            return _INVALID
        last, self._last = self._last, counter
        if last is None:
            return _OK
        delta = (counter - last) % COUNTER_MODULO
        if delta == 0:
            if frames_elapsed is not None and frames_elapsed >= COUNTER_MODULO - 0.5:
                laps = round(frames_elapsed / COUNTER_MODULO)
                return CounterResult(CounterVerdict.JUMP, COUNTER_MODULO * laps - 1)
            return _REPEATED
        lost = delta - 1
        if frames_elapsed is not None and frames_elapsed > delta + COUNTER_MODULO / 2:
            lost += COUNTER_MODULO * round((frames_elapsed - delta) / COUNTER_MODULO)
        if lost == 0:
            return _OK
        return CounterResult(CounterVerdict.JUMP, lost)
