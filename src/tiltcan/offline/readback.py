"""tiltcan's outputs (and a log's PotAngle) read back as arrays, a chunk of frames at a time.

What :func:`tiltcan.evaluation.decode_outputs` and :func:`~tiltcan.evaluation.pot_reference`
give for a log file, through the chunked readers (:mod:`tiltcan.offline.chunk_io`) and the
DBC's layouts in numpy (:mod:`tiltcan.offline.wirevec`) instead of python-can and cantools
per frame: the same checks in the same order (the frame's shape, then E2E, then the
values), the same values. Memory is the series kept, not the log.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable, Iterator

import numpy as np

from tiltcan.errors import LogFormatError
from tiltcan.offline.chunk_io import iter_chunks
from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.wirevec import MessageLayout, crc8, raw, scaled

if TYPE_CHECKING:
    from tiltcan.evaluation import Series
    from tiltcan.wire.table import MessageSpec, SignalSpec

CHUNK = 1 << 16
ARRAY_SUFFIXES = (".log", ".blf")  # the formats with numpy readers; others go through python-can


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


def output_series(path: Path, messages: Iterable["MessageSpec"], wanted: frozenset[str] | None,
                  wrap: Callable[[Iterator[FrameArrays]], Iterator[FrameArrays]] = lambda chunks: chunks
                  ) -> tuple[dict[str, "Series"], int] | None:
    """decode_outputs over the log at ``path`` for ``messages`` (tiltcan's outputs): SNA as
    nan, values unchecked; None when a message's layout has no array decoder. Two passes:
    the first counts each message's accepted frames, the second fills arrays of that size
    (memory is the series themselves, never a copy of them). ``wrap`` goes round each pass's
    chunks (a progress bar)."""
    from tiltcan.evaluation import Series

    kept: list[tuple["MessageSpec", tuple["SignalSpec", ...]]] = []
    for m in messages:
        if not MessageLayout(m).vectorised:
            return None
        kept.append((m, tuple(s for s in m.signals if wanted is None or s.name in wanted)))
    counts = [0] * len(kept)
    bad = 0
    for fa in wrap(iter_chunks(path, CHUNK)):
        for k, (m, _) in enumerate(kept):
            rows, refused = _rows(fa, m)
            counts[k] += rows.size
            bad += refused
    t = [np.empty(n) for n in counts]
    v = [{sig.name: np.empty(n) for sig in signals} for n, (_, signals) in zip(counts, kept)]
    at = [0] * len(kept)
    for fa in wrap(iter_chunks(path, CHUNK)):
        for k, (m, signals) in enumerate(kept):
            if not signals:
                continue
            rows, _ = _rows(fa, m)
            if not rows.size:
                continue
            a, b = at[k], at[k] + rows.size
            if b > counts[k]:
                raise LogFormatError(f"log {path}: changed while it was read")
            t[k][a:b] = fa.t[rows]
            e2e = m.e2e_names()
            words = MessageLayout.words(fa.data[rows])
            for sig in signals:
                x = np.asarray(scaled(sig, raw(sig, words)), dtype=np.float64)
                if sig.name not in e2e and sig.sna is not None:
                    x[x == sig.sna] = np.nan
                v[k][sig.name][a:b] = x
            at[k] = b
    out = {}
    for k, (m, signals) in enumerate(kept):
        if counts[k] and signals:
            for sig in signals:
                out[sig.name] = Series(t[k], v[k][sig.name])
    return out, bad


def pot_series(path: Path, message: "MessageSpec") -> "Series":
    """pot_reference over the log at ``path``: PotAngle of the frames of good shape and CRC
    whose values are neither SNA nor out of range (``Codec.decode``'s checks); two passes,
    as :func:`output_series`."""
    from tiltcan.evaluation import Series

    e2e = message.e2e_names()
    checked = tuple(s for s in message.signals if s.name not in e2e)

    def accepted(fa: FrameArrays) -> tuple[np.ndarray, np.ndarray]:
        rows, _ = _rows(fa, message)
        if not rows.size:
            return rows, np.zeros(0)
        words = MessageLayout.words(fa.data[rows])
        ok = np.ones(rows.size, dtype=bool)
        pot = np.zeros(0)
        for s in checked:
            x = np.asarray(scaled(s, raw(s, words)), dtype=np.float64)
            if s.sna is not None:
                ok &= x != s.sna
            ok &= (s.minimum <= x) & (x <= s.maximum)
            if s.name == "PotAngle":
                pot = x
        return rows[ok], pot[ok]

    n = sum(accepted(fa)[0].size for fa in iter_chunks(path, CHUNK))
    t, v = np.empty(n), np.empty(n)
    at = 0
    for fa in iter_chunks(path, CHUNK):
        rows, pot = accepted(fa)
        if at + rows.size > n:
            raise LogFormatError(f"log {path}: changed while it was read")
        t[at:at + rows.size], v[at:at + rows.size] = fa.t[rows], pot
        at += rows.size
    return Series(t[:at], v[:at])
