"""Whole logs into :class:`FrameArrays`, numpy on the raw text or bytes.

candump ``-L`` text and BLF have numpy parsers for their canonical shapes (what
candump, python-can and tiltcan write). Anything else in such a file (FD, remote or
error frames, odd spacing, garbage lines, BLF objects of other types) sends the whole
file to python-can's reader, the one the streaming path uses, so both paths read the
same frames and fail with the same error. ASC, CSV and TRC go through python-can.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tiltcan.errors import LogFormatError
from tiltcan.offline.candump import HEX, TS_OK, Parts, gather, line_bounds, parse_candump
from tiltcan.offline.frames import FrameArrays

__all__ = ["parse_candump", "parse_csv", "read_arrays"]


def read_arrays(path: Path | str) -> FrameArrays:
    """Every frame of the log at ``path``, as arrays (same frames as ``read_frames``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    arrays = None
    if path.is_file():
        try:
            if suffix == ".log":
                arrays = parse_candump(path.read_bytes())
            elif suffix == ".blf":
                from tiltcan.offline.blf import read_blf

                arrays = read_blf(path)
            elif suffix == ".csv":
                arrays = parse_csv(path.read_bytes())
        except OSError as exc:
            raise LogFormatError(f"input log {path}: cannot open: {exc.strerror or exc}") from exc
    if arrays is None:  # not canonical, or a format without a numpy parser: python-can
        from tiltcan.logs.formats import read_frames

        arrays = FrameArrays.from_messages(read_frames(path))
    return arrays


_B64 = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"):
    _B64[_c] = _i
_B64[ord("=")] = 0


def parse_csv(raw: bytes) -> FrameArrays | None:
    """python-can's CSV (``T,0xID,ext,remote,error,dlc,base64``) into arrays: rows of
    8-byte standard data frames vectorised, any other row through python-can's CSV reader,
    merged in file order; None if python-can refuses a row (it then reads the file)."""
    from tiltcan.offline.candump_lines import CSV_HEADER, timestamps

    head, sep, body = raw.partition(b"\n")
    if not sep or head.rstrip(b"\r") != CSV_HEADER or not body:
        return None
    n_total = len(body)
    buf = np.frombuffer(body + bytes(64), dtype=np.uint8)
    starts, ends = line_bounds(buf, n_total)
    n = starts.size
    commas = np.flatnonzero(buf == 44)
    if n == 0 or commas.size == 0:
        return None
    first = np.searchsorted(commas, starts)
    ok = np.searchsorted(commas, ends) - first == 6
    c = commas[np.minimum(first[:, None] + np.arange(6), commas.size - 1)]
    # "0x" + 3 hex digits, flags "0", dlc "8", 12 base64 characters ending in "="
    ok &= (c[:, 1] - c[:, 0] == 6) & (c[:, 2] - c[:, 1] == 2) & (c[:, 3] - c[:, 2] == 2) & \
        (c[:, 4] - c[:, 3] == 2) & (c[:, 5] - c[:, 4] == 2) & (ends - c[:, 5] == 13)
    ok &= (buf[c[:, 0] + 1] == 48) & (buf[c[:, 0] + 2] == 120) & (buf[c[:, 1] + 1] == 48) & \
        (buf[c[:, 2] + 1] == 48) & (buf[c[:, 3] + 1] == 48) & (buf[c[:, 4] + 1] == 56)
    id_nib = HEX[gather(buf, c[:, 0] + 3, np.full(n, 3), 3)]
    chars = gather(buf, c[:, 5] + 1, np.full(n, 12), 12)
    v = _B64[chars]
    ok &= (id_nib >= 0).all(axis=1) & (v >= 0).all(axis=1) & (chars[:, 11] == 61) & ~(chars[:, :11] == 61).any(axis=1)
    ts_width = np.where(ok, c[:, 0] - starts, 1)
    ok &= (ts_width > 0) & (ts_width <= 32)
    ts_width = np.where(ok, ts_width, 1)
    ts = gather(buf, starts, ts_width, int(ts_width.max()))
    ok &= (TS_OK[ts] | (ts == 0)).all(axis=1) & ((ts == 46).sum(axis=1) <= 1)
    bad = np.flatnonzero(~ok)
    if bad.size > max(100, n // 10):
        return None
    good = np.flatnonzero(ok)
    v = np.where(v < 0, 0, v)[good].astype(np.uint8)
    data = np.empty((good.size, 9), dtype=np.uint8)
    for g in range(3):
        a, b, cc, d = (v[:, 4 * g + i] for i in range(4))
        data[:, 3 * g] = (a << 2) | (b >> 4)
        data[:, 3 * g + 1] = ((b & 15) << 4) | (cc >> 2)
        data[:, 3 * g + 2] = ((cc & 3) << 6) | d
    id_nib = id_nib[good].astype(np.int64)
    fid = (id_nib[:, 0] << 8) | (id_nib[:, 1] << 4) | id_nib[:, 2]
    zeros = np.zeros(good.size, dtype=bool)
    fast = FrameArrays(timestamps(ts[good], ts_width[good]), fid, zeros, zeros.copy(), zeros.copy(),
                       np.full(good.size, 8, dtype=np.int64), np.ascontiguousarray(data[:, :8]), None)
    if not bad.size:
        return fast
    from tiltcan.offline.candump_lines import python_can_lines

    slow = python_can_lines([body[starts[i]:ends[i]] for i in bad.tolist()], csv=True)
    if slow is None:
        return None
    parts = Parts()
    parts.add(good, fast)
    for k, fa in slow:
        parts.add(np.full(len(fa), bad[k]), fa)
    return parts.merged() if parts.frames else fast
