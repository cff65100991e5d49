"""tiltcan's outputs (and a log's PotAngle) read back as arrays, a chunk of frames at a time.

What :func:`tiltcan.evaluation.decode_outputs` and :func:`~tiltcan.evaluation.pot_reference`
give for a log file, through the chunked readers (:mod:`tiltcan.offline.chunk_io`) and the
DBC's layouts in numpy (:mod:`tiltcan.offline.wirevec`) instead of python-can and cantools
per frame: the same checks in the same order (the frame's shape, then E2E, then the
values), the same values. Memory is the series kept, not the log.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Iterable

import numpy as np

from tiltcan.offline.chunk_io import iter_chunks
from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.wirevec import MessageLayout, crc8, raw, scaled

if TYPE_CHECKING:
    from tiltcan.evaluation import Series
    from tiltcan.wire.table import MessageSpec, SignalSpec

CHUNK = 1 << 16
ARRAY_SUFFIXES = (".log", ".blf")  # the formats with numpy readers; others go through python-can


class _Column:
    """A message's accepted frames: their times and the kept signals' values, in blocks."""

    def __init__(self, signals: tuple["SignalSpec", ...]) -> None:
        self.signals = signals
        self.t: list[np.ndarray] = []
        self.values: dict[str, list[np.ndarray]] = {s.name: [] for s in signals}


def _rows(fa: FrameArrays, message: "MessageSpec") -> tuple[np.ndarray, int]:
    """(rows of ``message`` with its length and a good CRC, rows of its standard ID refused:
    an error or remote frame, a wrong length, a bad CRC; Codec.decode's order)."""
    ours = (fa.fid == message.frame_id) & ~fa.ext
    mine = np.flatnonzero(ours)
    if not mine.size:
        return mine, 0
    ok = ~fa.err[mine] & ~fa.rtr[mine] & (fa.nbytes[mine] == message.length)
    if message.e2e_names()[0] is not None:
        data = fa.data[mine]
        ok &= crc8(message.frame_id, data) == data[:, 0]
    return mine[ok], int(mine.size - ok.sum())


def _values(fa: FrameArrays, rows: np.ndarray, signals: Iterable["SignalSpec"]) -> dict[str, np.ndarray]:
    words = MessageLayout.words(fa.data[rows])
    return {s.name: np.asarray(scaled(s, raw(s, words)), dtype=np.float64) for s in signals}


def output_series(path: Path, messages: Iterable["MessageSpec"], wanted: frozenset[str] | None
                  ) -> tuple[dict[str, "Series"], int] | None:
    """decode_outputs over the log at ``path`` for ``messages`` (tiltcan's outputs): SNA as
    nan, values unchecked; None when a message's layout has no array decoder."""
    from tiltcan.evaluation import Series

    cols: dict[str, tuple["MessageSpec", _Column]] = {}
    for m in messages:
        if not MessageLayout(m).vectorised:
            return None
        cols[m.name] = (m, _Column(tuple(s for s in m.signals if wanted is None or s.name in wanted)))
    bad = 0
    for fa in iter_chunks(path, CHUNK):
        for m, col in cols.values():
            rows, refused = _rows(fa, m)
            bad += refused
            if not rows.size or not col.signals:  # E2E-checked and counted, nothing kept
                continue
            col.t.append(fa.t[rows])
            e2e = m.e2e_names()
            for name, v in _values(fa, rows, col.signals).items():
                spec = next(s for s in col.signals if s.name == name)
                if name not in e2e and spec.sna is not None:
                    v = np.where(v == spec.sna, np.nan, v)
                col.values[name].append(v)
    out = {}
    for m, col in cols.values():  # each block freed once joined: at most one array held twice
        if not col.t:
            continue
        t = _joined(col.t)
        for name, parts in col.values.items():
            out[name] = Series(t, _joined(parts))
    return out, bad


def _joined(blocks: list[np.ndarray]) -> np.ndarray:
    """The blocks as one array; the list is emptied."""
    out = np.concatenate(blocks)
    blocks.clear()
    return out


def pot_series(path: Path, message: "MessageSpec") -> "Series":
    """pot_reference over the log at ``path``: PotAngle of the frames of good shape and CRC
    whose values are neither SNA nor out of range (``Codec.decode``'s checks)."""
    from tiltcan.evaluation import Series

    e2e = message.e2e_names()
    checked = tuple(s for s in message.signals if s.name not in e2e)
    pot = next(s for s in message.signals if s.name == "PotAngle")
    ts, vs = [], []
    for fa in iter_chunks(path, CHUNK):
        rows, _ = _rows(fa, message)
        if not rows.size:
            continue
        values = _values(fa, rows, checked)
        ok = np.ones(rows.size, dtype=bool)
        for s in checked:
            v = values[s.name]
            ok &= ~((v == s.sna) if s.sna is not None else np.zeros(v.size, dtype=bool))
            ok &= (s.minimum <= v) & (v <= s.maximum)
        ts.append(fa.t[rows][ok])
        vs.append(values[pot.name][ok])
    if not ts:
        return Series(np.zeros(0), np.zeros(0))
    return Series(_joined(ts), _joined(vs))
