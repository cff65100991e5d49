"""CAN log files by extension, through python-can's readers and writers.

Writers are made deterministic: the same frames give byte-identical files (python-can's
ASC writer puts the wall-clock time in its header; here it is the first frame's time).
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import can

from tiltcan.errors import LogFormatError

from tiltcan.logs.suffixes import READ_SUFFIXES, WRITE_SUFFIXES
from tiltcan.logs.suffixes import checked_suffix as _suffix

__all__ = ["READ_SUFFIXES", "WRITE_SUFFIXES", "FrameWriter", "read_frames"]


class _FixedDateASCWriter(can.ASCWriter):
    """ASC writer whose header date is a given time, not the time of writing."""

    def __init__(self, file: Path, start_time: float, **kwargs: object) -> None:
        self._start_time = start_time
        super().__init__(str(file), **kwargs)

    def _format_header_datetime(self, dt: datetime) -> str:
        fixed = datetime.fromtimestamp(self._start_time, tz=timezone.utc).replace(tzinfo=None)
        return super()._format_header_datetime(fixed)


def read_frames(path: Path | str) -> Iterator[can.Message]:
    """Every frame of a log, in file order; errors become LogFormatError."""
    path = Path(path)
    _suffix(path, READ_SUFFIXES, "input log")
    if not path.exists():
        raise LogFormatError(f"input log {path}: no such file")
    if not path.is_file():
        raise LogFormatError(f"input log {path}: not a file")
    try:
        reader = can.LogReader(str(path))
    except OSError as exc:
        raise LogFormatError(f"input log {path}: cannot open: {exc.strerror or exc}") from exc
    except Exception as exc:  # python-can readers raise assorted errors on bad headers
        raise LogFormatError(f"input log {path}: not a readable log: {exc}") from exc
    count = 0
    try:
        with reader:
            for msg in reader:
                count += 1
                yield msg
    except Exception as exc:  # python-can's readers: ValueError, OSError, struct.error in a truncated BLF, ...
        raise LogFormatError(f"input log {path}: unreadable after frame {count}: {exc}") from exc


class FrameWriter:
    """Writes frames to a log chosen by extension; opens lazily at the first frame."""

    def __init__(self, path: Path | str, channel: str | int | None = None) -> None:
        self.path = Path(path)
        self.suffix = _suffix(self.path, WRITE_SUFFIXES, "output log")
        parent = self.path.parent
        if not parent.is_dir():
            raise LogFormatError(f"output log {self.path}: folder {parent} does not exist")
        self.channel = channel
        self._writer: can.io.generic.MessageWriter | None = None
        self.frames = 0

    def _open(self, start_time: float) -> None:
        try:
            if self.suffix == ".asc":
                self._writer = _FixedDateASCWriter(self.path, start_time)
            elif self.suffix == ".log":
                self._writer = can.CanutilsLogWriter(str(self.path), channel=self.channel or "vcan0")
            else:
                self._writer = can.Logger(str(self.path))
        except OSError as exc:
            raise LogFormatError(f"output log {self.path}: cannot write: {exc.strerror or exc}") from exc

    def write(self, msg: can.Message) -> None:
        if self._writer is None:
            self._open(msg.timestamp)
        if self.channel is not None and msg.channel is None:
            msg.channel = self.channel
        try:
            self._writer.on_message_received(msg)  # type: ignore[union-attr]
        except OSError as exc:
            raise LogFormatError(f"output log {self.path}: write failed: {exc.strerror or exc}") from exc
        self.frames += 1

    def close(self) -> None:
        if self._writer is None:
            self._open(0.0)
        try:
            self._writer.stop()  # type: ignore[union-attr]
        except OSError as exc:
            raise LogFormatError(f"output log {self.path}: write failed: {exc.strerror or exc}") from exc

    def __enter__(self) -> "FrameWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
