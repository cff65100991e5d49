"""The wire layer over arrays: E2E Profile 1 CRC, decode and encode per message ID.

Signal layouts (start bit, length, sign, scaling) are cantools' own, read from the DBC's
generated table (:mod:`tiltcan.wire.table`); the conversions are cantools' formulas
(``raw * scale + offset``, and back with its rounding), applied to numpy arrays.
Little-endian (Intel) integer signals are packed with shifts on a 64-bit word; a message
with any other layout is encoded frame by frame by cantools itself.
"""

from __future__ import annotations

import math

import numpy as np

from tiltcan.wire import contract
from tiltcan.wire.table import MessageSpec, SignalSpec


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


_WORDS: list[np.ndarray] = []


def _word_tables() -> np.ndarray:
    """[4, 65536]: what each little-endian 16-bit word of an 8-byte payload adds to the CRC.

    The table step is linear over GF(2) (``_CRC[x ^ y] == _CRC[x] ^ _CRC[y]``), so the CRC
    of bytes 1..7 is the XOR of each byte's part: byte k alone, then 7 - k zero bytes
    (``_CRC`` applied 8 - k times), and of the data ID's part (zero bytes after it)."""
    if not _WORDS:
        part = {}
        x = np.arange(256, dtype=np.uint8)
        for k in range(7, 0, -1):
            x = _CRC[x]
            part[k] = x
        w = np.arange(1 << 16)
        lo, hi = w & 0xFF, w >> 8
        _WORDS.append(np.stack([part[1][hi]] + [part[2 * j][lo] ^ part[2 * j + 1][hi] for j in (1, 2, 3)]))
    return _WORDS[0]


def preload() -> None:
    """Build the CRC's word tables now (before a process pool forks)."""
    _word_tables()


def crc8(frame_id: int, data: np.ndarray) -> np.ndarray:
    """Profile 1 CRC (data-ID mode BOTH, start 0, no final XOR) of each row's bytes from 1 on."""
    head = _CRC[_CRC[frame_id & 0xFF] ^ ((frame_id >> 8) & 0xFF)]
    if data.shape[1] == 8 and data.shape[0] >= 64:  # four lookups a row in the words' tables
        for _ in range(7):
            head = _CRC[head]  # the data ID's part: seven zero bytes after it
        u = _word_tables()
        w = np.ascontiguousarray(data).view("<u2")
        crc = u[0][w[:, 0]]
        crc ^= u[1][w[:, 1]]
        crc ^= u[2][w[:, 2]]
        crc ^= u[3][w[:, 3]]
        crc ^= head
        return crc
    crc = np.full(data.shape[0], head, dtype=np.uint8)
    for col in range(1, data.shape[1]):
        crc = _CRC[crc ^ data[:, col]]
    return crc


def raw(signal: SignalSpec, word: np.ndarray) -> np.ndarray:
    """The signal's raw values from little-endian 64-bit payload words."""
    r = ((word >> np.uint64(signal.start)) & np.uint64((1 << signal.length) - 1)).astype(np.int64)
    if signal.is_signed:
        r = np.where(r >= 1 << (signal.length - 1), r - (1 << signal.length), r)
    return r


def scaled(signal: SignalSpec, r: np.ndarray) -> np.ndarray:
    """cantools' raw_to_scaled, on an array (float64 for scaled signals)."""
    return np.asarray(signal.scaled(r))


def to_raw(signal: SignalSpec, x: np.ndarray) -> np.ndarray:
    """cantools' numeric_scaled_to_raw, on an array of finite values (identity and linear
    conversions: ``round(x)`` and ``round((x - offset) / scale)``; Python's round and
    np.rint both round half to even)."""
    if signal.conversion == "identity":
        return np.rint(x).astype(np.int64)
    return np.rint((x - signal.offset) / signal.scale).astype(np.int64)


class MessageLayout:
    """One message's signals, ready for array decode/encode."""

    def __init__(self, message: MessageSpec) -> None:
        self.name = message.name
        self.frame_id = message.frame_id
        self.length = message.length
        self.vectorised = not message.is_multiplexed and all(
            s.byte_order == "little_endian" and not s.is_float and s.conversion != "linear_integer"
            and s.start + s.length <= 64
            for s in message.signals
        )
        self.signals = {s.name: s for s in message.signals}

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
        for name, sig in self.signals.items():
            x = values[name]
            mask = sna.get(name)
            if mask is not None and mask.any():
                r = to_raw(sig, np.where(mask, 0.0, x))
                r = np.where(mask, sig.sna_raw, r)
            else:
                r = to_raw(sig, x)
            bits = r.astype(np.uint64) & np.uint64((1 << sig.length) - 1)
            word |= bits << np.uint64(sig.start)
        out = word.view(np.uint8).reshape(n, 8).copy()
        if self.length < 8:
            out[:, self.length:] = 0
        return out

    def _encode_slow(self, values: dict[str, np.ndarray], sna: dict[str, np.ndarray], n: int) -> np.ndarray:
        from tiltcan.wire import Codec

        message = Codec().message(self.name)  # cantools' own encoder for layouts not packed here
        out = np.zeros((n, 8), dtype=np.uint8)
        for i in range(n):
            row: dict[str, object] = {}
            for name in self.signals:
                m = sna.get(name)
                row[name] = contract.SNA if m is not None and m[i] else float(values[name][i])
            data = message.encode(row, strict=False, padding=False)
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
