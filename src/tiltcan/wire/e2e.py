"""AUTOSAR E2E Profile 1 (data-ID mode BOTH) as the wire contract specifies it.

Byte 0 is the CRC-8 (SAE J1850: polynomial 0x1D, start 0x00, no final XOR, not
reflected) over the data ID's low byte, its high byte, then payload bytes 1..7; the
low nibble of byte 1 is the alive counter 0..14 (15 is never sent). The data ID is the
frame's 11-bit CAN ID. The CRC itself is computed by the ``autosar-e2e`` package
(C code); the counter bookkeeping is here.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from e2e.p01 import E2E_P01_DATAID_BOTH, e2e_p01_check, e2e_p01_protect

COUNTER_MODULO = 15  # counter runs 0..14
COUNTER_INVALID = 15


def protect(can_id: int, data: bytearray) -> None:
    """Write the Profile 1 CRC into ``data[0]`` (the counter in ``data[1]`` is kept)."""
    e2e_p01_protect(data, can_id, data_id_mode=E2E_P01_DATAID_BOTH, increment_counter=False)


def crc_of(can_id: int, data: bytes) -> int:
    """The Profile 1 CRC that ``data`` (8 bytes, byte 0 ignored) should carry."""
    work = bytearray(data)
    protect(can_id, work)
    return work[0]


def crc_ok(can_id: int, data: bytes | bytearray) -> bool:
    """True if byte 0 of ``data`` is the right CRC for ``can_id`` and bytes 1..7.

    Good frames take the package's check (no copy); it also refuses counter 15,
    so a refusal is settled by computing the CRC itself: the CRC verdict stays
    separate from the counter's.
    """
    if len(data) < 2:
        return False
    if isinstance(data, bytearray) and e2e_p01_check(data, can_id, data_id_mode=E2E_P01_DATAID_BOTH):
        return True
    return crc_of(can_id, data) == data[0]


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
