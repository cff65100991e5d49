"""Output arrays to a log: candump ``-L`` text in bulk, other formats through
:class:`tiltcan.logs.FrameWriter` (python-can's writers, as the streaming path)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tiltcan.errors import LogFormatError
from tiltcan.offline.candump_text import candump_text
from tiltcan.logs.suffixes import WRITE_SUFFIXES, checked_suffix

if TYPE_CHECKING:
    from tiltcan.logs.formats import FrameWriter
    from tiltcan.offline.engine import Outputs


def candump_channel(channel: object) -> str:
    """The channel name CanutilsLogWriter writes: vcan0 by default, canN for a number."""
    name = "vcan0" if channel is None else channel
    if isinstance(name, int) or (isinstance(name, str) and name.isdigit()):
        return f"can{name}"
    return str(name)


class OutputWriter:
    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.suffix = checked_suffix(self.path, WRITE_SUFFIXES, "output log")
        if not self.path.parent.is_dir():
            raise LogFormatError(f"output log {self.path}: folder {self.path.parent} does not exist")

    def write(self, out: "Outputs", channel: object) -> None:
        if self.suffix == ".log":
            self._write_candump(out, channel)
        elif self.suffix == ".blf":
            self._write_blf(out, channel)
        else:
            self._write_python_can(out, channel)

    def _write_blf(self, out: "Outputs", channel: object) -> None:
        """As python-can's BLFWriter (tiltcan.offline.blf), built in memory, written once."""
        from tiltcan.offline.blf import blf_bytes

        try:
            self.path.write_bytes(blf_bytes(out.t, out.fid, out.data, channel))
        except OSError as exc:
            raise LogFormatError(f"output log {self.path}: cannot write: {exc.strerror or exc}") from exc

    def _write_candump(self, out: "Outputs", channel: object) -> None:
        """As python-can's CanutilsLogWriter (channel vcan0 by default, canN for a number,
        a timestamp never below the previous one, received frames flagged R)."""
        t = np.maximum.accumulate(out.t) if out.t.size else out.t
        text = candump_text(t, out.fid, out.data, candump_channel(channel))
        try:
            self.path.write_bytes(text)
        except OSError as exc:
            raise LogFormatError(f"output log {self.path}: cannot write: {exc.strerror or exc}") from exc

    def _write_python_can(self, out: "Outputs", channel: object) -> None:
        from tiltcan.logs.formats import FrameWriter

        with FrameWriter(self.path) as writer:
            write_messages(writer, out, channel)


def write_messages(writer: "FrameWriter", out: "Outputs", channel: object) -> None:
    """The output rows as python-can messages (standard IDs, 8 bytes) on ``channel``."""
    import can

    data = out.data
    for i, (ts, fid) in enumerate(zip(out.t.tolist(), out.fid.tolist())):
        msg = can.Message(timestamp=ts, arbitration_id=fid, is_extended_id=False, dlc=8,
                          data=bytearray(data[i].tobytes()))
        if channel is not None:
            msg.channel = channel
        writer.write(msg)
