"""E2E Profile 1 CRC over arrays (offline/wirevec.crc8) against the CRC-8 SAE J1850 definition."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.offline.wirevec import crc8


def _bitwise(frame_id: int, row: bytes) -> int:
    """Poly 0x1D, start 0, no final XOR, over the data ID (low byte, high byte) then bytes 1..."""
    crc = 0
    for byte in (frame_id & 0xFF, (frame_id >> 8) & 0xFF, *row[1:]):
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


@pytest.mark.parametrize("rows", [0, 1, 63, 64, 200])
@pytest.mark.parametrize("width", [8, 5])
def test_crc8_is_the_bitwise_crc(rows: int, width: int) -> None:
    rng = np.random.default_rng(rows * 10 + width)
    data = rng.integers(0, 256, (rows, width), dtype=np.uint8)
    for frame_id in (0x000, 0x100, 0x102, 0x7FF, 0x1ABCDE):
        got = crc8(frame_id, data)
        assert got.dtype == np.uint8 and got.shape == (rows,)
        assert got.tolist() == [_bitwise(frame_id, bytes(r)) for r in data]
    if rows:  # a strided view (not contiguous) reads the same bytes
        assert np.array_equal(crc8(0x101, data[::2]), crc8(0x101, np.ascontiguousarray(data[::2])))
