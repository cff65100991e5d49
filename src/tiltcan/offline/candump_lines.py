"""candump lines the fixed-width tier (:mod:`tiltcan.offline.candump`) did not take.

:func:`general_lines`: canonical lines anywhere in a file, positions found by search;
:func:`python_can_lines`: any other line through python-can's own reader.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from tiltcan.offline.candump import HEX, TS_OK, _channel, gather
from tiltcan.offline.frames import FrameArrays

if TYPE_CHECKING:
    from tiltcan.offline.candump import Parts

CSV_HEADER = b"timestamp,arbitration_id,extended,remote,error,dlc,data"  # python-can's CSV header row


def general_lines(raw: bytes, buf: np.ndarray, starts: np.ndarray, ends: np.ndarray, line_no: np.ndarray,
                  parts: "Parts") -> np.ndarray | None:
    """The canonical ones of these lines (``(T) CHANNEL ID#DATA [R|T]``) into ``parts``; the
    line numbers of the others, or None if no line can be canonical."""
    n_total = len(raw)
    n = starts.size
    spaces = np.flatnonzero(buf == 32)
    closes = np.flatnonzero(buf == 41)
    hashes = np.flatnonzero(buf == 35)
    if n == 0 or not (spaces.size and closes.size and hashes.size):
        return None
    ok = buf[starts] == 40  # "("
    first_space = np.searchsorted(spaces, starts)
    n_spaces = np.searchsorted(spaces, ends) - first_space
    ok &= (n_spaces == 2) | (n_spaces == 3)
    ci = np.searchsorted(closes, starts)
    hi = np.searchsorted(hashes, starts)
    ok &= (np.searchsorted(closes, ends) - ci == 1) & (np.searchsorted(hashes, ends) - hi == 1)
    close, hash_ = closes[np.minimum(ci, closes.size - 1)], hashes[np.minimum(hi, hashes.size - 1)]
    s1 = spaces[np.minimum(first_space, spaces.size - 1)]
    s2 = spaces[np.minimum(first_space + 1, spaces.size - 1)]
    three = n_spaces == 3
    s3 = np.where(three, spaces[np.minimum(first_space + 2, spaces.size - 1)], ends)
    ok &= (s1 == close + 1) & (s2 > s1 + 1) & (hash_ == s2 + 4) & (s3 > hash_)  # 3-digit IDs only
    flag = buf[np.minimum(s3 + 1, n_total - 1)]
    ok &= ~three | ((ends == s3 + 2) & np.isin(flag, list(b"RTrt")))
    ts_width = np.where(ok, close - starts - 1, 1)
    ok &= (ts_width > 0) & (ts_width <= 16)
    ts_width = np.where(ok, ts_width, 1)
    ts_bytes = gather(buf, starts + 1, ts_width, int(ts_width.max()))
    ok &= (TS_OK[ts_bytes] | (ts_bytes == 0)).all(axis=1) & ((ts_bytes == 46).sum(axis=1) <= 1)
    id_nib = HEX[gather(buf, s2 + 1, np.full(n, 3), 3)]
    hex_width = np.where(ok, s3 - hash_ - 1, 0)
    ok &= (id_nib >= 0).all(axis=1) & (hex_width % 2 == 0) & (hex_width >= 0) & (hex_width <= 16)
    hex_width = np.where(ok, hex_width, 0)
    data_nib = HEX[gather(buf, hash_ + 1, hex_width, 16)]
    inside = np.arange(16) < hex_width[:, None]
    ok &= ~(inside & (data_nib < 0)).any(axis=1)
    bad = np.flatnonzero(~ok)
    good = np.flatnonzero(ok)
    if not good.size:
        return line_no[bad]
    data_nib = np.where(inside, data_nib, 0)[good]
    data = (data_nib[:, 0::2] * 16 + data_nib[:, 1::2]).astype(np.uint8)
    id_nib = id_nib[good].astype(np.int64)
    fid = (id_nib[:, 0] << 8) | (id_nib[:, 1] << 4) | id_nib[:, 2]
    zeros = np.zeros(good.size, dtype=bool)
    fast = FrameArrays(timestamps(ts_bytes[good], ts_width[good]), fid, zeros, zeros.copy(), zeros.copy(),
                       (hex_width[good] // 2).astype(np.int64), data, _channel(raw, s1[good[0]] + 1, s2[good[0]]))
    parts.add(line_no[good], fast)
    return line_no[bad]


def python_can_lines(lines: list[bytes], csv: bool = False) -> list[tuple[int, FrameArrays]] | None:
    """Each odd line through python-can's candump (or CSV) reader: (line number, its frames)."""
    import io

    from can.io.canutils import CanutilsLogReader
    from can.io.csv import CSVReader

    out = []
    for k, line in enumerate(lines):
        try:
            text = line.decode("utf-8")
            if csv:
                msgs = list(CSVReader(io.StringIO(CSV_HEADER.decode() + "\n" + text + "\n")))
            else:
                msgs = list(CanutilsLogReader(io.StringIO(text + "\n")))
        except Exception:  # python-can's parse errors have no common base: the whole file decides
            return None
        out.append((k, FrameArrays.from_messages(msgs)))
    return out


def timestamps(ts: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Decimal timestamps, each the double nearest its text (as Python's float()).

    The digits of each form an integer N < 2**53 with k decimals, and N / 10**k is one
    correctly rounded division (10**k is exact for k <= 22): the double nearest the
    decimal, as float() gives. Longer texts use numpy's string parser."""
    rows = np.arange(ts.shape[0])
    dots = np.argmax(ts == 46, axis=1)
    has_dot = ts[rows, dots] == 46
    dots = np.where(has_dot, dots, width)
    decimals = np.where(has_dot, width - dots - 1, 0)
    digits = width - has_dot
    if (digits <= 15).all() and (width > has_dot).all():
        d = ts.astype(np.int64) - 48
        n = np.zeros(ts.shape[0], dtype=np.int64)
        for col in range(ts.shape[1]):
            use = (col < width) & (col != dots)
            n = np.where(use, n * 10 + d[:, col], n)
        return n / 10.0 ** decimals
    return ts.view(f"S{ts.shape[1]}").ravel().astype(np.float64)
