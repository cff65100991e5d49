"""The integrity of a vehicle message: its own checksum (by opendbc) and its alive counter.

The vendors' checksums (VW MQB's AUTOSAR CRC with per-message data IDs, Toyota's byte
sum, Honda's nibble sum, Subaru, Chrysler, Tesla, ...) are opendbc's: :func:`opendbc_checksum`
takes the checksum function opendbc's own parser uses for that DBC and message, nothing
here re-implements one. The counter is judged per frame (:class:`VehicleCounter`): a
counter that does not move is a frozen sender; one that jumps by more than the time since
the last frame explains is corrupt. Both make that frame's input invalid.
"""

from __future__ import annotations

import enum
from typing import Callable

from tiltcan.errors import ConfigError

Checker = Callable[[bytes], bool]


def opendbc_checksum(opendbc_name: str, address: int, where: str) -> tuple[Checker | None, tuple[int, int, bool] | None]:
    """(checksum check, counter (lsb, size, little endian)) of one message as opendbc knows it.

    ``None`` where opendbc has no checksum (or counter) for that DBC's message."""
    try:
        from opendbc.can.dbc import DBC, SignalType
        from opendbc.can.parser import get_raw_value
    except ImportError as exc:
        raise ConfigError(f"{where}: check = 'vehicle' needs the opendbc package (pip install tiltcan[vehicle])") from exc
    try:
        dbc = DBC(opendbc_name)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{where}: opendbc cannot read the vehicle DBC {opendbc_name}: {exc}") from exc
    msg = dbc.addr_to_msg.get(address)
    if msg is None:
        return None, None
    checksum = next((s for s in msg.sigs.values() if s.calc_checksum is not None), None)
    counter = next((s for s in msg.sigs.values() if s.type == SignalType.COUNTER), None)
    check: Checker | None = None
    if checksum is not None:
        calc = checksum.calc_checksum

        def check(data: bytes, _sig=checksum, _calc=calc, _addr=address) -> bool:
            return bool(get_raw_value(data, _sig) == _calc(_addr, _sig, bytearray(data)))

    layout = (counter.lsb, counter.size, counter.is_little_endian) if counter is not None else None
    return check, layout


class CounterVerdict(enum.Enum):
    OK = "ok"
    FROZEN = "frozen"       # the same value again: the sender's data did not move on
    JUMP = "jump"           # further than the time since the last frame explains
    LOST = "lost"           # frames missing, as many as the time says: the frame is used


class VehicleCounter:
    """A vehicle message's alive counter, modulo ``2**bits`` (every value is sent).

    The time a jump is weighed against runs from the previous frame *received* (whatever
    its verdict), not the last one used: a sender whose counter is frozen keeps sending,
    and sixteen frozen frames must not pass for one lap of a silent one."""

    __slots__ = ("modulo", "last", "last_t")

    def __init__(self, bits: int) -> None:
        self.modulo = 1 << bits
        self.last: int | None = None
        self.last_t = float("nan")

    def reset(self) -> None:
        self.last = None

    def update(self, counter: int, t: float, period: float) -> tuple[CounterVerdict, int]:
        """(verdict, frames lost) of a frame received at ``t``; ``period``: the message's (nan: unknown)."""
        frames_elapsed = (t - self.last_t) / period if period > 0.0 else None
        self.last_t = t
        last, self.last = self.last, counter
        if last is None:
            return CounterVerdict.OK, 0
        delta = (counter - last) % self.modulo
        if delta == 1:
            return CounterVerdict.OK, 0
        if delta == 0:
            if frames_elapsed is not None and frames_elapsed >= self.modulo - 0.5:
                return CounterVerdict.LOST, self.modulo * round(frames_elapsed / self.modulo) - 1
            return CounterVerdict.FROZEN, 0
        if frames_elapsed is None:
            return CounterVerdict.LOST, delta - 1
        laps = round((frames_elapsed - delta) / self.modulo)
        if laps < 0 or abs(frames_elapsed - delta - laps * self.modulo) > 1.5:
            return CounterVerdict.JUMP, 0
        return CounterVerdict.LOST, delta - 1 + laps * self.modulo
