"""candump ``-L`` text into :class:`FrameArrays`, numpy on the raw bytes.

Three tiers, one result (the frames python-can's ``CanutilsLogReader`` reads):

1. *Fixed-width runs.* A recorder writes every line of a stretch with the same width
   (``(%f) CHANNEL ID#DATA R``: the timestamp's width changes only when its integer part
   gains a digit). Consecutive lines of equal length are a 2-D byte matrix without any
   gather; each column is checked against the run's first line (same ``(``, ``)``,
   spaces, ``#``, dot, flag; digits, hex digits and channel characters where they
   belong) and decoded column-wise.
2. *Any canonical line* that is not in such a run (or fails its check): the general
   per-line parser, positions found by search.
3. *Everything else* (error, remote, FD or extended frames, odd spacing, CRLF): one line
   at a time through python-can's own reader, merged in file order; if python-can refuses
   a line, or most lines are odd, python-can reads the whole file (and reports the same
   error as the streaming path).
"""

from __future__ import annotations

import numpy as np

from tiltcan.offline.frames import FrameArrays

HEX = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"0123456789abcdef"):
    HEX[_c] = _i
for _i, _c in enumerate(b"ABCDEF"):
    HEX[_c] = 10 + _i
TS_OK = np.zeros(256, dtype=bool)
TS_OK[list(b"0123456789.")] = True
_CHANNEL_OK = np.ones(256, dtype=bool)  # what the general parser lets through in a channel name
_CHANNEL_OK[list(b" )#\n")] = False
_FLAGS = np.zeros(256, dtype=bool)
_FLAGS[list(b"RTrt")] = True
_MIN_RUN = 16  # shorter runs of equal-length lines go to the general parser
_PAD = 64  # bytes of zero padding after the text: gathers never run off the end


def gather(buf: np.ndarray, start: np.ndarray, width: np.ndarray, cols: int) -> np.ndarray:
    """Bytes ``buf[start : start + width]`` per row, zero-padded to ``cols`` columns
    (``buf`` carries at least ``cols`` bytes of padding at its end)."""
    j = np.arange(cols, dtype=np.int64)
    out = buf[start[:, None] + j]
    out *= j < width[:, None]
    return out


def line_bounds(buf: np.ndarray, n_total: int) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of each non-empty line in the first ``n_total`` bytes of ``buf``."""
    nl = np.flatnonzero(buf[:n_total] == 10)
    starts = np.concatenate(([0], nl + 1))
    ends = np.concatenate((nl, [n_total]))
    keep = ends > starts
    return starts[keep], ends[keep]


def digits_to_time(digits: np.ndarray, decimals: int | np.ndarray) -> np.ndarray:
    """Rows of decimal digits (integers, at most 15 columns) as the doubles float() gives.

    The digits form an integer N < 2**53 and N / 10**k is one correctly rounded division
    (10**k is exact for k <= 22): the double nearest the decimal text."""
    n = np.zeros(digits.shape[0], dtype=np.int64)
    for col in range(digits.shape[1]):
        n = n * 10 + digits[:, col]
    return n / 10.0 ** decimals


class Parts:
    """Frames decoded so far, each block with the line numbers it came from."""

    def __init__(self) -> None:
        self.lines: list[np.ndarray] = []
        self.frames: list[FrameArrays] = []

    def add(self, lines: np.ndarray, frames: FrameArrays) -> None:
        if lines.size:
            self.lines.append(lines)
            self.frames.append(frames)

    def merged(self) -> FrameArrays:
        """Every block, in line order; the first frame's channel is the first line's."""
        if len(self.frames) == 1:
            return self.frames[0]
        line_of = np.concatenate(self.lines)
        in_order = bool((line_of[1:] >= line_of[:-1]).all())  # runs one after another: no sort
        order = None if in_order else np.argsort(line_of, kind="stable")
        first = min(range(len(self.frames)), key=lambda k: int(self.lines[k][0]))

        def cat(name: str) -> np.ndarray:
            joined = np.concatenate([getattr(p, name) for p in self.frames])
            return joined if order is None else joined[order]

        return FrameArrays(cat("t"), cat("fid"), cat("ext"), cat("err"), cat("rtr"), cat("nbytes"),
                           cat("data"), self.frames[first].first_channel)


_PAIRS: list[np.ndarray] = []


def _pair_table() -> np.ndarray:
    """Two hex digits read as one little-endian uint16 -> their byte (-1: not hex)."""
    if not _PAIRS:
        code = np.arange(1 << 16)
        hi, lo = HEX[code & 0xFF], HEX[code >> 8]
        _PAIRS.append(np.where((hi >= 0) & (lo >= 0), hi * 16 + lo, -1).astype(np.int16))
    return _PAIRS[0]


def preload() -> None:
    """Build the lookup tables now (before a process pool forks)."""
    _pair_table()


def _channel(raw: bytes, start: int, stop: int) -> object:
    name = raw[start:stop].decode("ascii", "replace")
    return int(name) if name.isdigit() else name


def _fixed_run(raw: bytes, buf: np.ndarray, start: int, rows: int, width: int) -> tuple[np.ndarray, FrameArrays] | None:
    """``rows`` lines of ``width`` bytes (newline included) from ``start``: (ok rows, their frames)."""
    m = buf[start:start + rows * width].reshape(rows, width)
    t = m[0]
    if t[0] != 40 or t[-1] != 10:
        return None
    line = bytes(t)
    close, hash_ = line.find(b")"), line.find(b"#")
    s1, s2 = close + 1, line.find(b" ", close + 3)  # a channel name of 1 or more
    if close < 2 or line[s1] != 32 or s2 < 0 or hash_ != s2 + 4:
        return None
    tail = line[hash_ + 1:-1]
    flag = tail.endswith((b" R", b" T", b" r", b" t"))
    hex_width = len(tail) - 2 * flag
    if hex_width % 2 or hex_width > 16 or b" " in tail[:hex_width]:
        return None
    dot = line.find(b".", 1, close)
    ts_cols = [c for c in range(1, close) if c != dot]
    if not 0 < len(ts_cols) <= 15:
        return None
    # per row: the run's punctuation where the first line has it, digits, channel, hex
    ok = (m[:, 0] == 40) & (m[:, close] == 41) & (m[:, s1] == 32) & (m[:, s2] == 32) & (m[:, hash_] == 35)
    if dot > 0:
        ok &= m[:, dot] == 46
    if flag:
        ok &= (m[:, -3] == 32) & _FLAGS[m[:, -2]]
    digits = m[:, ts_cols] - 48  # uint8: anything but a digit wraps above 9
    table = _pair_table()
    id_hi = table[m[:, s2 + 1:s2 + 3].view("<u2")[:, 0]]  # the ID's first two hex digits as one byte
    id_lo = HEX[m[:, s2 + 3]]
    bad_id = (id_hi < 0) | (id_lo < 0)
    if bad_id.any():
        ok &= ~bad_id
    pairs = table[m[:, hash_ + 1:hash_ + 1 + hex_width].view("<u2")]  # rows' last axis is contiguous
    chan = m[:, s1 + 1:s2]
    if (chan == chan[0]).all():  # one channel name in the run (the usual case): judge it once
        bad_chan = np.broadcast_to(~_CHANNEL_OK[chan[0]], chan.shape)
    else:
        bad_chan = ~_CHANNEL_OK[chan]
    for bad_cells in (digits > 9, bad_chan, pairs < 0):
        if bad_cells.any():  # rare: one pass over the cells decides most runs
            ok &= ~bad_cells.any(axis=1)
    if not ok.all():
        keep = np.flatnonzero(ok)
        if keep.size < rows // 2:
            return None
        digits, id_hi, id_lo, pairs = digits[keep], id_hi[keep], id_lo[keep], pairs[keep]
    else:
        keep = np.arange(rows)
    n = keep.size
    payload = np.zeros((n, 8), dtype=np.uint8)
    payload[:, :hex_width // 2] = pairs
    fid = (id_hi.astype(np.int64) << 4) | id_lo
    zeros = np.zeros(n, dtype=bool)
    row0 = start + int(keep[0]) * width
    frames = FrameArrays(digits_to_time(digits, close - dot - 1 if dot > 0 else 0), fid, zeros, zeros.copy(),
                         zeros.copy(), np.full(n, hex_width // 2, dtype=np.int64), payload,
                         _channel(raw, row0 + s1 + 1, row0 + s2))
    return keep, frames


def _fixed_runs(raw: bytes, buf: np.ndarray, starts: np.ndarray, ends: np.ndarray, parts: Parts) -> np.ndarray:
    """Tier 1 over every run of equal-length, back-to-back lines; the lines it left."""
    n = starts.size
    length = ends - starts
    # a run breaks where the length changes or an empty line sits between two lines
    brk = np.flatnonzero((length[1:] != length[:-1]) | (starts[1:] != ends[:-1] + 1)) + 1
    bounds = np.concatenate(([0], brk, [n]))
    done = np.zeros(n, dtype=bool)
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        if b - a < _MIN_RUN:
            continue
        got = _fixed_run(raw, buf, int(starts[a]), b - a, int(length[a]) + 1)
        if got is not None:
            keep, frames = got
            parts.add(keep + a, frames)
            done[keep + a] = True
    return np.flatnonzero(~done)


def parse_candump(raw: bytes) -> FrameArrays | None:
    """candump ``-L`` lines ``(T) CHANNEL ID#DATA [R|T]`` into arrays (tiers above);
    None when python-can must read the whole file."""
    from tiltcan.offline.candump_lines import general_lines, python_can_lines

    n_total = len(raw)
    if n_total == 0:
        return None
    # the fixed-width runs read whole lines, newline included: inside the text if it ends with one
    buf = np.frombuffer(raw if raw.endswith(b"\n") else raw + bytes(_PAD), dtype=np.uint8)
    starts, ends = line_bounds(buf, n_total)
    if starts.size == 0:
        return None
    parts = Parts()
    rest = _fixed_runs(raw, buf, starts, ends, parts)
    if rest.size:
        padded = buf if buf.size > n_total else np.frombuffer(raw + bytes(_PAD), dtype=np.uint8)  # gathers run past
        bad = general_lines(raw, padded, starts[rest], ends[rest], rest, parts)
        if bad is None or bad.size > max(100, starts.size // 10):
            return None  # mostly another shape: python-can reads it all
        if bad.size:
            slow = python_can_lines([raw[starts[i]:ends[i]] for i in bad.tolist()])
            if slow is None:
                return None
            for k, fa in slow:
                parts.add(np.full(len(fa), bad[k]), fa)
    if not parts.frames:
        return None
    return parts.merged()
