"""Whole logs into :class:`FrameArrays`, numpy on the raw text or bytes.

candump ``-L`` text and BLF have numpy parsers for their canonical shapes (what
candump, python-can and tiltcan write). Anything else in such a file (FD, remote or
error frames, odd spacing, garbage lines, BLF objects of other types) sends the whole
file to python-can's reader, the one the streaming path uses, so both paths read the
same frames and fail with the same error. ASC, CSV and TRC go through python-can.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from tiltcan.errors import LogFormatError
from tiltcan.offline.frames import FrameArrays

_HEX = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"0123456789abcdef"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"ABCDEF"):
    _HEX[_c] = 10 + _i
_TS_OK = np.zeros(256, dtype=bool)
_TS_OK[list(b"0123456789.")] = True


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
                arrays = _read_blf(path)
            elif suffix == ".csv":
                arrays = parse_csv(path.read_bytes())
        except OSError as exc:
            raise LogFormatError(f"input log {path}: cannot open: {exc.strerror or exc}") from exc
    if arrays is None:  # not canonical, or a format without a numpy parser: python-can
        from tiltcan.logs.formats import read_frames

        arrays = FrameArrays.from_messages(read_frames(path))
    return arrays


def _gather(buf: np.ndarray, start: np.ndarray, width: np.ndarray, cols: int) -> np.ndarray:
    """Bytes ``buf[start : start + width]`` per row, zero-padded to ``cols`` columns
    (``buf`` carries at least ``cols`` bytes of padding at its end)."""
    j = np.arange(cols, dtype=np.int64)
    out = buf[start[:, None] + j]
    out *= j < width[:, None]
    return out


def _line_bounds(buf: np.ndarray, n_total: int) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of each non-empty line in the first ``n_total`` bytes of ``buf``."""
    nl = np.flatnonzero(buf[:n_total] == 10)
    starts = np.concatenate(([0], nl + 1))
    ends = np.concatenate((nl, [n_total]))
    keep = ends > starts
    return starts[keep], ends[keep]


def parse_candump(raw: bytes) -> FrameArrays | None:
    """candump ``-L`` lines ``(T) CHANNEL ID#DATA [R|T]`` into arrays.

    Lines of any other shape (error, remote, FD or extended frames, odd spacing, CRLF) are
    parsed one by one by python-can's own reader and merged in file order. None when
    python-can refuses one of them, or most lines are odd: then python-can reads the whole
    file (and reports the same error as the streaming path)."""
    n_total = len(raw)
    buf = np.frombuffer(raw + bytes(64), dtype=np.uint8)  # padded: gathers never run off the end
    if n_total == 0:
        return None
    starts, ends = _line_bounds(buf, n_total)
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
    ts_bytes = _gather(buf, starts + 1, ts_width, int(ts_width.max()))
    ok &= (_TS_OK[ts_bytes] | (ts_bytes == 0)).all(axis=1) & ((ts_bytes == 46).sum(axis=1) <= 1)
    id_nib = _HEX[_gather(buf, s2 + 1, np.full(n, 3), 3)]
    hex_width = np.where(ok, s3 - hash_ - 1, 0)
    ok &= (id_nib >= 0).all(axis=1) & (hex_width % 2 == 0) & (hex_width >= 0) & (hex_width <= 16)
    hex_width = np.where(ok, hex_width, 0)
    data_nib = _HEX[_gather(buf, hash_ + 1, hex_width, 16)]
    inside = np.arange(16) < hex_width[:, None]
    ok &= ~(inside & (data_nib < 0)).any(axis=1)
    bad = np.flatnonzero(~ok)
    if bad.size > max(100, n // 10):
        return None  # mostly another shape: python-can reads it all
    good = np.flatnonzero(ok)
    data_nib = np.where(inside, data_nib, 0)[good]
    data = (data_nib[:, 0::2] * 16 + data_nib[:, 1::2]).astype(np.uint8)
    id_nib = id_nib[good].astype(np.int64)
    fid = (id_nib[:, 0] << 8) | (id_nib[:, 1] << 4) | id_nib[:, 2]
    zeros = np.zeros(good.size, dtype=bool)
    fast = FrameArrays(_timestamps(ts_bytes[good], ts_width[good]), fid, zeros, zeros.copy(), zeros.copy(),
                       (hex_width[good] // 2).astype(np.int64), data, None)
    if good.size:
        channel = raw[s1[good[0]] + 1 : s2[good[0]]].decode("ascii", "replace")
        fast.first_channel = int(channel) if channel.isdigit() else channel
    if not bad.size:
        return fast
    slow = _python_can_lines([raw[starts[i]:ends[i]] for i in bad.tolist()])
    if slow is None:
        return None
    return _merge(fast, good, slow, bad)


def _python_can_lines(lines: list[bytes], csv: bool = False) -> list[tuple[int, FrameArrays]] | None:
    """Each odd line through python-can's candump (or CSV) reader: (line number, its frames)."""
    import io

    from can.io.canutils import CanutilsLogReader
    from can.io.csv import CSVReader

    out = []
    for k, line in enumerate(lines):
        try:
            text = line.decode("utf-8")
            if csv:
                msgs = list(CSVReader(io.StringIO(_CSV_HEADER.decode() + "\n" + text + "\n")))
            else:
                msgs = list(CanutilsLogReader(io.StringIO(text + "\n")))
        except Exception:  # python-can's parse errors have no common base: the whole file decides
            return None
        out.append((k, FrameArrays.from_messages(msgs)))
    return out


def _merge(fast: FrameArrays, good: np.ndarray, slow: list[tuple[int, FrameArrays]], bad: np.ndarray) -> FrameArrays:
    """The canonical lines' frames and the odd lines' frames, in line order."""
    line_of = [good] + [np.full(len(fa), bad[k]) for k, fa in slow]
    parts = [fast] + [fa for _, fa in slow]
    order = np.argsort(np.concatenate(line_of), kind="stable")

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in parts])[order]

    first = None
    firsts = [(int(good[0]), fast.first_channel)] if good.size else []
    firsts += [(int(bad[k]), fa.first_channel) for k, fa in slow if len(fa)]
    if firsts:
        first = min(firsts, key=lambda x: x[0])[1]
    return FrameArrays(cat("t"), cat("fid"), cat("ext"), cat("err"), cat("rtr"), cat("nbytes"),
                       np.concatenate([p.data for p in parts])[order], first)


def _timestamps(ts: np.ndarray, width: np.ndarray) -> np.ndarray:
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


_B64 = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"):
    _B64[_c] = _i
_B64[ord("=")] = 0
_CSV_HEADER = b"timestamp,arbitration_id,extended,remote,error,dlc,data"


def parse_csv(raw: bytes) -> FrameArrays | None:
    """python-can's CSV (``T,0xID,ext,remote,error,dlc,base64``) into arrays: rows of
    8-byte standard data frames vectorised, any other row through python-can's CSV reader,
    merged in file order; None if python-can refuses a row (it then reads the file)."""
    head, sep, body = raw.partition(b"\n")
    if not sep or head.rstrip(b"\r") != _CSV_HEADER or not body:
        return None
    n_total = len(body)
    buf = np.frombuffer(body + bytes(64), dtype=np.uint8)
    starts, ends = _line_bounds(buf, n_total)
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
    id_nib = _HEX[_gather(buf, c[:, 0] + 3, np.full(n, 3), 3)]
    chars = _gather(buf, c[:, 5] + 1, np.full(n, 12), 12)
    v = _B64[chars]
    ok &= (id_nib >= 0).all(axis=1) & (v >= 0).all(axis=1) & (chars[:, 11] == 61) & ~(chars[:, :11] == 61).any(axis=1)
    ts_width = np.where(ok, c[:, 0] - starts, 1)
    ok &= (ts_width > 0) & (ts_width <= 32)
    ts_width = np.where(ok, ts_width, 1)
    ts = _gather(buf, starts, ts_width, int(ts_width.max()))
    ok &= (_TS_OK[ts] | (ts == 0)).all(axis=1) & ((ts == 46).sum(axis=1) <= 1)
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
    fast = FrameArrays(_timestamps(ts[good], ts_width[good]), fid, zeros, zeros.copy(), zeros.copy(),
                       np.full(good.size, 8, dtype=np.int64), np.ascontiguousarray(data[:, :8]), None)
    if not bad.size:
        return fast
    slow = _python_can_lines([body[starts[i]:ends[i]] for i in bad.tolist()], csv=True)
    return None if slow is None else _merge(fast, good, slow, bad)


# BLF object layout (python-can's writer: header v1 + CAN_MESSAGE, 48 bytes, no padding)
_OBJ_SIZE = 48
_LOG_CONTAINER = 10
_CAN_MESSAGE, _CAN_MESSAGE2 = 1, 86


def _read_blf(path: Path) -> FrameArrays | None:
    import struct

    from can.io.blf import BLFReader

    try:
        reader = BLFReader(str(path))
    except Exception:  # the streaming reader reports it (same error text)
        return None
    try:
        start = reader.start_timestamp
        rest = reader.file.read()
    finally:
        reader.stop()
    chunks = []
    pos = 0
    while pos + 16 <= len(rest):
        sig, _hs, _hv, size, kind = struct.unpack_from("<4sHHLL", rest, pos)
        if sig != b"LOBJ" or size < 32 or pos + size > len(rest):
            return None
        if kind == _LOG_CONTAINER:
            method = struct.unpack_from("<H", rest, pos + 16)[0]
            body = rest[pos + 32 : pos + size]
            if method == 0:
                chunks.append(body)
            elif method == 2:
                try:
                    chunks.append(zlib.decompressobj().decompress(body))
                except zlib.error:
                    return None
            else:
                return None
        pos += size + size % 4
    if pos != len(rest):
        return None
    blob = b"".join(chunks)
    if len(blob) % _OBJ_SIZE:
        return None
    objs = np.frombuffer(blob, dtype=np.uint8).reshape(-1, _OBJ_SIZE)
    n = objs.shape[0]
    if n == 0:
        return None
    head = objs[:, :16].copy().view("<u4")  # sig, hs|hv, size, type
    if not ((head[:, 0] == 0x4A424F4C) & (head[:, 1] == (1 << 16) | 32) & (head[:, 2] == _OBJ_SIZE)).all():
        return None
    if not np.isin(head[:, 3], (_CAN_MESSAGE, _CAN_MESSAGE2)).all():
        return None
    tflags = objs[:, 16:20].copy().view("<u4").ravel()
    ticks = objs[:, 24:32].copy().view("<u8").ravel()
    if ticks.max() >= 2**53:
        return None
    # python-can: float(Decimal(ticks) * 1e-5 or 1e-9) + start; an IEEE division by the
    # exact 1e5 / 1e9 is the same correctly rounded value
    t = np.where(tflags == 1, ticks / 1e5, ticks / 1e9) + start
    channel = objs[:, 32:34].copy().view("<u2").ravel().astype(np.int64) - 1
    mflags = objs[:, 34]
    dlc = objs[:, 35].astype(np.int64)
    can_id = objs[:, 36:40].copy().view("<u4").ravel().astype(np.int64)
    nbytes = np.minimum(dlc, 8)
    data = objs[:, 40:48].copy()
    data[np.arange(8) >= nbytes[:, None]] = 0
    return FrameArrays(t, can_id & 0x1FFFFFFF, (can_id & 0x80000000) != 0, np.zeros(n, dtype=bool),
                       (mflags & 0x80) != 0, nbytes, data, int(channel[0]))
