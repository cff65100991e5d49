"""Logs read and written a chunk at a time (the chunked engine's I/O).

Reading: candump ``-L`` text a block of lines at a time through the numpy parser
(:func:`tiltcan.offline.candump.parse_candump`); a block it does not take goes through
python-can's candump reader line by line, the reader the streaming path uses. Other
formats come from python-can's readers (BLF one container at a time), a chunk of frames at
a time. Writing: candump text appended per chunk, other formats through one python-can
writer kept open (:class:`tiltcan.logs.FrameWriter`). Neither holds the whole log.
"""

from __future__ import annotations

from itertools import islice
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, Iterator

import numpy as np

from tiltcan.errors import LogFormatError
from tiltcan.offline.candump_text import candump_text
from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.writers import OutputWriter, candump_channel, write_messages

if TYPE_CHECKING:
    from tiltcan.offline.engine import Outputs

BLOCK_BYTES = 4 << 20  # candump text per parse: ~90,000 lines
BLF_BATCH_BYTES = 4 << 20  # BLF objects per decode: ~87,000 frames


def iter_chunks(source: Path | str, chunk_frames: int) -> Iterator[FrameArrays]:
    """The frames of ``source`` in file order, ``chunk_frames`` at a time (the last chunk shorter)."""
    path = Path(source)
    suffix = path.suffix.lower()
    if suffix == ".log" and path.is_file():
        blocks = _candump_blocks(path)
    elif suffix == ".blf" and path.is_file():
        blocks = _blf_blocks(path, chunk_frames)
    else:
        blocks = _python_can_blocks(path, chunk_frames)
    pending: list[FrameArrays] = []
    held = 0
    for fa in blocks:
        pending.append(fa)
        held += len(fa)
        while held >= chunk_frames:
            joined = _concat(pending)
            yield joined.rows(0, chunk_frames)
            rest = joined.rows(chunk_frames, len(joined))
            pending, held = ([rest] if len(rest) else []), len(rest)
    if held:
        yield _concat(pending)


def _candump_blocks(path: Path) -> Iterator[FrameArrays]:
    from tiltcan.offline.candump import parse_candump

    try:
        f: BinaryIO = path.open("rb")
    except OSError as exc:
        raise LogFormatError(f"input log {path}: cannot open: {exc.strerror or exc}") from exc
    with f:
        tail = b""
        while True:
            try:
                block = f.read(BLOCK_BYTES)
            except OSError as exc:
                raise LogFormatError(f"input log {path}: cannot read: {exc.strerror or exc}") from exc
            if not block:
                text, tail = tail, b""
            else:
                cut = block.rfind(b"\n")
                if cut < 0:
                    tail += block
                    continue
                text, tail = tail + block[:cut + 1], block[cut + 1:]
            if text:
                fa = parse_candump(text)
                yield fa if fa is not None else _by_python_can(path, text)
            if not block:
                return


def _by_python_can(path: Path, text: bytes) -> FrameArrays:
    """A block the numpy parser does not take: each line through python-can's candump reader
    (as the streaming path reads it); a line it refuses fails the log as the stream's reader does."""
    from tiltcan.offline.candump_lines import python_can_lines

    lines = [line for line in text.split(b"\n") if line]
    got = python_can_lines(lines)
    if got is None:
        from tiltcan.logs.formats import read_frames

        for _ in read_frames(path):  # raises the stream's error at the line python-can refuses
            pass
        raise LogFormatError(f"input log {path}: a line python-can's candump reader refuses")
    parts = [fa for _, fa in got if len(fa)]
    return _concat(parts) if parts else _empty(None)


def _blf_blocks(path: Path, chunk_frames: int) -> Iterator[FrameArrays]:
    """BLF a few containers at a time (numpy); from where the file is not canonical on,
    python-can's reader (the frames already read skipped)."""
    from tiltcan.offline.blf import iter_blf

    done = 0
    try:
        for fa in iter_blf(path, BLF_BATCH_BYTES):
            if fa is None:
                yield from _python_can_blocks(path, chunk_frames, skip=done)
                return
            done += len(fa)
            yield fa
    except OSError as exc:
        raise LogFormatError(f"input log {path}: cannot read: {exc.strerror or exc}") from exc


def _python_can_blocks(path: Path, chunk_frames: int, skip: int = 0) -> Iterator[FrameArrays]:
    from tiltcan.logs.formats import read_frames

    frames = islice(read_frames(path), skip, None)
    while True:
        batch = list(islice(frames, chunk_frames))
        if not batch:
            return
        yield FrameArrays.from_messages(batch)


def _empty(channel: object) -> FrameArrays:
    z = np.zeros(0, dtype=bool)
    return FrameArrays(np.zeros(0), np.zeros(0, dtype=np.int64), z, z.copy(), z.copy(), np.zeros(0, dtype=np.int64),
                       np.zeros((0, 8), dtype=np.uint8), channel)


def _concat(parts: list[FrameArrays]) -> FrameArrays:
    if len(parts) == 1:
        return parts[0]
    first = next((p.first_channel for p in parts if len(p)), parts[0].first_channel)
    return FrameArrays(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                         ("t", "fid", "ext", "err", "rtr", "nbytes", "data")), first)


class OutputAppender(OutputWriter):
    """:class:`OutputWriter`'s bytes, written a chunk at a time (``append``, then ``close``)."""

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)  # the suffix and the folder checked before anything is read
        self._file: BinaryIO | None = None
        self._writer = None
        self._t_max = -np.inf

    def append(self, out: "Outputs", channel: object) -> None:
        if self.suffix == ".log":
            self._append_candump(out, channel)
        else:
            self._append_python_can(out, channel)

    def _append_candump(self, out: "Outputs", channel: object) -> None:
        """As CanutilsLogWriter: vcan0 by default, canN for a number, a timestamp never
        below the previous one (carried across chunks), received frames flagged R."""
        name = candump_channel(channel)
        try:
            if self._file is None:
                self._file = self.path.open("wb")
            if not out.t.size:
                return
            t = np.maximum.accumulate(np.concatenate(([self._t_max], out.t)))[1:]
            self._t_max = float(t[-1])
            self._file.write(candump_text(t, out.fid, out.data, name))
        except OSError as exc:
            raise LogFormatError(f"output log {self.path}: cannot write: {exc.strerror or exc}") from exc

    def _append_python_can(self, out: "Outputs", channel: object) -> None:
        from tiltcan.logs.formats import FrameWriter

        if self._writer is None:
            self._writer = FrameWriter(self.path)
        write_messages(self._writer, out, channel)

    def close(self, channel: object = None) -> None:
        """Finish the file (an empty output is still written, as the whole-log writer does)."""
        if self.suffix == ".log":
            if self._file is None:
                self._append_candump(_no_outputs(), channel)
            if self._file is not None:
                self._file.close()
                self._file = None
        else:
            if self._writer is None:
                self._append_python_can(_no_outputs(), channel)
            writer, self._writer = self._writer, None
            writer.close()  # type: ignore[union-attr]


def _no_outputs() -> "Outputs":
    from tiltcan.offline.engine import Outputs

    return Outputs(np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 8), dtype=np.uint8))
