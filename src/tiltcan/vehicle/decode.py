"""One vehicle message's frame -> one input role's values, in the spec's units and sign.

Order, as a receiver must judge a frame: its shape (length), the message's integrity
(checksum, then counter), its quality bit, the signal's "invalid" raw values, then the
value's range. Each failure is a :class:`Rejected` naming the counter it goes to and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from tiltcan.vehicle.integrity import CounterVerdict, VehicleCounter

if TYPE_CHECKING:
    import can

# What a rejected vehicle frame counts in (tiltcan.pipeline.diagnostics.Counters): per reason,
# and the spec's totals (DiagE2EErrors, DiagInvalidFrames) it also adds to.
CHECKSUM, COUNTER, QUALITY, INVALID = "input_checksum", "input_counter", "input_quality", "invalid_frames"
TOTAL = {CHECKSUM: "e2e_errors", COUNTER: "e2e_errors", QUALITY: "invalid_frames", INVALID: None}


class Rejected(Exception):
    """A vehicle frame that cannot be used: ``counter`` (a Counters field) and ``reason``."""

    def __init__(self, counter: str, reason: str) -> None:
        super().__init__(reason)
        self.counter = counter
        self.reason = reason


@dataclass(frozen=True)
class ValueSignal:
    """One signal carrying one of the role's values (``target``: tiltcan's signal name)."""

    target: str
    name: str
    raw_to_scaled: Callable[[int], float]
    factor: float        # unit conversion x scale x sign
    offset: float
    lo: float            # the role's range (tiltcan's DBC)
    hi: float


class VehicleRole:
    """Decodes the frames of one vehicle message for one input role."""

    def __init__(self, role: str, message: object, values: tuple[ValueSignal, ...], *,
                 check: str, checksum: Callable[[bytes], bool] | None,
                 counter: tuple[str | None, int] | None, counter_bits: tuple[int, int, bool] | None,
                 direction: tuple[str, int] | None, quality: tuple[str, int] | None,
                 invalid_raw: frozenset[int], invalid_above: int | None, source_address: int | None, pgn: int | None) -> None:
        self.role = role
        self.message = message
        self.name: str = message.name  # type: ignore[attr-defined]
        self.frame_id: int = message.frame_id  # type: ignore[attr-defined]
        self.extended: bool = bool(message.is_extended_frame)  # type: ignore[attr-defined]
        self.length: int = message.length  # type: ignore[attr-defined]
        self._decode = message.decode  # type: ignore[attr-defined]
        self.values = values
        self.check = check
        self._checksum = checksum
        self._counter_signal = counter[0] if counter else None
        self._counter_bits = counter_bits
        self.counter = VehicleCounter(counter[1]) if counter else None
        self._direction = direction
        self._quality = quality
        self._invalid_raw = invalid_raw
        self._invalid_above = invalid_above
        self.source_address = source_address
        self.pgn = pgn

    def fresh(self) -> "VehicleRole":
        """The same decoder with its own counter state (one per pipeline: the map is cached)."""
        import copy

        role = copy.copy(self)
        if self.counter is not None:
            role.counter = VehicleCounter(self.counter.modulo.bit_length() - 1)
        return role

    def _raw_counter(self, data: bytes, raw: dict[str, int]) -> int:
        if self._counter_signal is not None:
            return int(raw[self._counter_signal])
        lsb, size, little = self._counter_bits  # type: ignore[misc]  # opendbc's layout
        from opendbc.can.parser import get_raw_value  # only with check = vehicle
        from opendbc.can.dbc import Signal

        return int(get_raw_value(data, Signal("COUNTER", lsb, lsb + size - 1, lsb, size, False, 1, 0, little)))

    def decode(self, msg: "can.Message", period: float) -> tuple[dict[str, float], int]:
        """(tiltcan signal name -> value, frames lost before it) of a frame received at
        ``msg.timestamp``, ``period`` the input's (nan: not yet known); raises :class:`Rejected`."""
        return self.decode_data(bytes(msg.data), msg.timestamp, period)

    def decode_data(self, data: bytes, t: float, period: float) -> tuple[dict[str, float], int]:
        """:meth:`decode` of a frame's payload (the batch engine's way in)."""
        if len(data) != self.length:
            raise Rejected(INVALID, f"{self.role}: {self.name} DLC {len(data)}, the DBC has {self.length}")
        if self._checksum is not None and not self._checksum(data):
            raise Rejected(CHECKSUM, f"{self.role}: {self.name} bad checksum")
        try:
            raw = self._decode(data, decode_choices=False, scaling=False)
        except Exception as exc:  # cantools' decode errors have no common base
            raise Rejected(INVALID, f"{self.role}: undecodable {self.name}") from exc
        lost = 0
        if self.counter is not None:
            verdict, lost = self.counter.update(self._raw_counter(data, raw), t, period)
            if verdict is CounterVerdict.FROZEN or verdict is CounterVerdict.JUMP:
                raise Rejected(COUNTER, f"{self.role}: {self.name} counter {verdict.value}")
        if self._quality is not None and int(raw[self._quality[0]]) != self._quality[1]:
            raise Rejected(QUALITY, f"{self.role}: {self.name} {self._quality[0]} says invalid")
        negative = self._direction is not None and int(raw[self._direction[0]]) == self._direction[1]
        out = {}
        for v in self.values:
            r = raw[v.name]
            if int(r) in self._invalid_raw or (self._invalid_above is not None and r > self._invalid_above):
                raise Rejected(INVALID, f"{self.role}: {self.name} {v.name} invalid value")
            x = v.raw_to_scaled(r) * v.factor
            if negative:
                x = -x
            x += v.offset
            if not (math.isfinite(x) and v.lo <= x <= v.hi):
                raise Rejected(INVALID, f"{self.role}: {self.name} {v.name} outside [{v.lo:g}, {v.hi:g}]")
            out[v.target] = x
        return out, lost
