"""The wire layer over arrays: E2E Profile 1 CRC, decode and encode per message ID.

Signal layouts (start bit, length, sign) and conversions come from the cantools
message objects of :class:`tiltcan.wire.Codec`; the conversions are cantools' own,
applied to numpy arrays. Little-endian (Intel) signals are packed with shifts on a
64-bit word; a message with any other layout is encoded frame by frame by cantools.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from cantools.database.conversion import (
    IdentityConversion,
    LinearConversion,
    NamedSignalConversion,
)

from tiltcan.wire import contract


def _crc_table() -> np.ndarray:
    """CRC-8 SAE J1850 (poly 0x1D) table, as the wire contract words it."""
    table = np.zeros(256, dtype=np.uint8)
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table[byte] = crc
    return table


_CRC = _crc_table()


def crc8(frame_id: int, data: np.ndarray) -> np.ndarray:
    """Profile 1 CRC (data-ID mode BOTH, start 0, no final XOR) of each row's bytes from 1 on."""
    crc = np.full(data.shape[0], _CRC[frame_id & 0xFF], dtype=np.uint8)
    crc = _CRC[crc ^ np.uint8((frame_id >> 8) & 0xFF)]
    for col in range(1, data.shape[1]):
        crc = _CRC[crc ^ data[:, col]]
    return crc


def _base(conversion: object) -> object:
    return conversion._conversion if isinstance(conversion, NamedSignalConversion) else conversion  # noqa: SLF001


@dataclass(frozen=True)
class SignalLayout:
    name: str
    start: int
    length: int
    signed: bool
    conversion: object  # cantools' conversion (numeric part)
    sna_raw: int | None

    def raw(self, word: np.ndarray) -> np.ndarray:
        """The signal's raw values from little-endian 64-bit payload words."""
        raw = ((word >> np.uint64(self.start)) & np.uint64((1 << self.length) - 1)).astype(np.int64)
        if self.signed:
            raw = np.where(raw >= 1 << (self.length - 1), raw - (1 << self.length), raw)
        return raw

    def scaled(self, raw: np.ndarray) -> np.ndarray:
        """cantools' raw_to_scaled, on an array (float64 for scaled signals)."""
        return np.asarray(self.conversion.raw_to_scaled(raw, False))  # type: ignore[attr-defined]

    def to_raw(self, x: np.ndarray) -> np.ndarray:
        """cantools' numeric_scaled_to_raw, on an array of finite values."""
        conv = self.conversion
        # cantools: round(x) (Identity) and round((x - offset) / scale) (Linear); Python's
        # round and np.rint both round half to even
        if isinstance(conv, IdentityConversion) and not conv.is_float:
            return np.rint(x).astype(np.int64)
        if isinstance(conv, LinearConversion) and not conv.is_float:
            return np.rint((x - conv.offset) / conv.scale).astype(np.int64)
        return np.array([conv.numeric_scaled_to_raw(float(v)) for v in x], dtype=np.int64)  # type: ignore[attr-defined]


def _sna_raw(signal: object) -> int | None:
    for raw, name in (signal.choices or {}).items():  # type: ignore[attr-defined]
        if str(name) == contract.SNA:
            return int(raw)
    return None


class MessageLayout:
    """One message's signals, ready for array decode/encode."""

    def __init__(self, message: object) -> None:
        self.message = message
        self.name: str = message.name  # type: ignore[attr-defined]
        self.frame_id: int = message.frame_id  # type: ignore[attr-defined]
        self.length: int = message.length  # type: ignore[attr-defined]
        signals = message.signals  # type: ignore[attr-defined]
        self.vectorised = not message.is_multiplexed() and all(  # type: ignore[attr-defined]
            s.byte_order == "little_endian" and not s.conversion.is_float and s.start + s.length <= 64
            for s in signals
        )
        self.signals = {
            s.name: SignalLayout(s.name, s.start, s.length, s.is_signed, _base(s.conversion), _sna_raw(s))
            for s in signals
        }

    @staticmethod
    def words(data: np.ndarray) -> np.ndarray:
        """Rows of 8 bytes as little-endian 64-bit words."""
        return np.ascontiguousarray(data).view("<u8").ravel()

    def encode(self, values: dict[str, np.ndarray], sna: dict[str, np.ndarray]) -> np.ndarray:
        """Rows of payload bytes [N, 8] from raw-ready values (finite) and SNA masks.

        ``values[name]`` holds the clamped physical values; where ``sna[name]`` is True the
        signal carries its SNA raw value instead."""
        n = len(next(iter(values.values())))
        if not self.vectorised:
            return self._encode_slow(values, sna, n)
        word = np.zeros(n, dtype=np.uint64)
        for name, lay in self.signals.items():
            x = values[name]
            mask = sna.get(name)
            if mask is not None and mask.any():
                raw = lay.to_raw(np.where(mask, 0.0, x))
                raw = np.where(mask, lay.sna_raw, raw)
            else:
                raw = lay.to_raw(x)
            bits = raw.astype(np.uint64) & np.uint64((1 << lay.length) - 1)
            word |= bits << np.uint64(lay.start)
        out = word.view(np.uint8).reshape(n, 8).copy()
        if self.length < 8:
            out[:, self.length:] = 0
        return out

    def _encode_slow(self, values: dict[str, np.ndarray], sna: dict[str, np.ndarray], n: int) -> np.ndarray:
        out = np.zeros((n, 8), dtype=np.uint8)
        for i in range(n):
            row: dict[str, object] = {}
            for name in self.signals:
                m = sna.get(name)
                row[name] = contract.SNA if m is not None and m[i] else float(values[name][i])
            data = self.message.encode(row, strict=False, padding=False)  # type: ignore[attr-defined]
            out[i, : len(data)] = np.frombuffer(data, dtype=np.uint8)
        return out


def clamp(x: np.ndarray, lo: float, hi: float, has_sna: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """The codec's _clamped over an array: (value, SNA mask). Non-finite values become
    SNA if the signal has one, else its minimum (else 0)."""
    x = np.asarray(x, dtype=np.float64)
    bad = ~np.isfinite(x)
    y = np.where(x < lo, lo, np.where(x > hi, hi, x))
    if not bad.any():
        return y, None
    if has_sna:
        return np.where(bad, 0.0, y), bad
    return np.where(bad, lo if math.isfinite(lo) else 0.0, y), None
