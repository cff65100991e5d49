"""Frames to candump ``-L`` text in bulk, byte for byte as python-can's CanutilsLogWriter
writes them (``(T) CHANNEL ID#DATA R``, T as Python's ``%f``), as rows of one byte matrix.

The timestamp is the only delicate part: ``%f`` rounds the exact binary value to the
microsecond, half to even. Whole seconds and the fraction are split exactly
(``t - floor(t)`` is exact), the fraction scaled by 1e6 with an error below 1e-10 us, and
every value whose scaled fraction lies within :data:`NEAR_HALF` of a half is formatted by
Python itself. Anything else (a negative, huge or non-finite time, an extended ID) is left
to :func:`text_lines`, Python's formatting for every line.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

NEAR_HALF = 1e-6      # us; the scaled fraction's own error is < 1e-10 us
T_LIMIT = 1e10        # s; below it at most 10 digits of whole seconds, micro-seconds exact in int64
_HEX = np.frombuffer(b"0123456789ABCDEF", dtype=np.uint8)
_PAIRS = np.frombuffer("".join(f"{b:02X}" for b in range(256)).encode(), dtype=np.uint8).reshape(256, 2)


def text_lines(t: NDArray[np.float64], fid: NDArray[np.int64], data: NDArray[np.uint8], name: str) -> bytes:
    """The reference: one Python-formatted line per frame."""
    hexes = data.tobytes().hex().upper()
    return "".join(
        f"({ts:f}) {name} {f:03X}#{hexes[16 * i:16 * i + 16]} R\n"
        for i, (ts, f) in enumerate(zip(t.tolist(), fid.tolist()))
    ).encode()


def candump_text(t: NDArray[np.float64], fid: NDArray[np.int64], data: NDArray[np.uint8], name: str) -> bytes:
    """Bytes of the log; ``data`` is (n, 8) uint8, ``t`` seconds, ``fid`` standard IDs."""
    n = t.size
    if n == 0:
        return b""
    if (not np.isfinite(t).all() or t.min() < 0.0 or t.max() >= T_LIMIT or fid.min() < 0
            or fid.max() > 0xFFF or data.shape != (n, 8)):
        return text_lines(t, fid, data, name)
    micro = _micro_seconds(t)
    seconds = micro // 1_000_000
    digits = np.ones(n, dtype=np.int64)
    for k in range(1, 10):
        digits += seconds >= 10**k
    name_b = np.frombuffer(name.encode(), dtype=np.uint8)
    chunks = []
    cuts = np.flatnonzero(np.diff(digits)) + 1  # t is non-decreasing here: equal widths in runs
    for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, n]):
        chunks.append(_rows(micro[lo:hi], int(digits[lo]), fid[lo:hi], data[lo:hi], name_b))
    return b"".join(chunks)


def _micro_seconds(t: NDArray[np.float64]) -> NDArray[np.int64]:
    """round-half-even(t * 1e6) of t's exact value, as ``%f`` rounds it."""
    whole = np.floor(t)
    scaled = (t - whole) * 1e6  # t - floor(t) is exact; the product's error < 1e-10
    frac = scaled - np.floor(scaled)
    micro = whole.astype(np.int64) * 1_000_000 + np.rint(scaled).astype(np.int64)
    for i in np.flatnonzero(np.abs(frac - 0.5) < NEAR_HALF).tolist():
        micro[i] = int(f"{float(t[i]):f}".replace(".", ""))  # Python decides ties and near-ties
    return micro


def _rows(micro: NDArray[np.int64], n_digits: int, fid: NDArray[np.int64], data: NDArray[np.uint8],
          name_b: NDArray[np.uint8]) -> bytes:
    """Lines of equal width: ``(`` digits ``.`` 6 digits ``) `` name `` `` 3 hex ``#`` 16 hex `` R\\n``."""
    m = micro.size
    width = 1 + n_digits + 1 + 6 + 2 + name_b.size + 1 + 3 + 1 + 16 + 3
    rows = np.empty((m, width), dtype=np.uint8)
    rows[:, 0] = ord("(")
    col = 1
    for power in range(n_digits + 5, -1, -1):  # whole-second digits, then the six after the point
        if power == 5:
            rows[:, col] = ord(".")
            col += 1
        rows[:, col] = (micro // 10**power) % 10 + 48
        col += 1
    rows[:, col:col + 2] = np.frombuffer(b") ", dtype=np.uint8)
    col += 2
    rows[:, col:col + name_b.size] = name_b
    col += name_b.size
    rows[:, col] = ord(" ")
    col += 1
    for shift in (8, 4, 0):
        rows[:, col] = _HEX[(fid >> shift) & 0xF]
        col += 1
    rows[:, col] = ord("#")
    col += 1
    rows[:, col:col + 16] = _PAIRS[data].reshape(m, 16)
    col += 16
    rows[:, col:] = np.frombuffer(b" R\n", dtype=np.uint8)
    return rows.tobytes()
