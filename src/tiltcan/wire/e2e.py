"""AUTOSAR E2E Profile 1 (data-ID mode BOTH) as the wire contract specifies it.

Byte 0 is the CRC-8 (SAE J1850: polynomial 0x1D, start 0x00, no final XOR, not
reflected) over the data ID's low byte, its high byte, then payload bytes 1..7; the
low nibble of byte 1 is the alive counter 0..14 (15 is never sent). The data ID is the
frame's 11-bit CAN ID. The CRC itself is computed by the ``autosar-e2e`` package
(C code); the counter bookkeeping is in :mod:`tiltcan.wire.counter`.
"""

from __future__ import annotations

from e2e.p01 import E2E_P01_DATAID_BOTH, e2e_p01_check, e2e_p01_protect

# The alive-counter bookkeeping lives in tiltcan.wire.counter (the batch engine needs it
# without the ``autosar-e2e`` package: start-up of ``tiltcan process``); re-exported here.
from tiltcan.wire.counter import (COUNTER_INVALID, COUNTER_MODULO, CounterResult, CounterTracker,  # noqa: F401
                                  CounterVerdict, next_counter)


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
