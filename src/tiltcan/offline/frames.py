"""A log as columns: one row per frame, in file order."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np


@dataclass
class FrameArrays:
    """Frames as arrays. ``data`` is zero-padded to 8 bytes; ``nbytes`` is len(msg.data)."""

    t: np.ndarray          # float64 timestamps, s
    fid: np.ndarray        # int64 arbitration IDs (29 bits)
    ext: np.ndarray        # bool, extended ID
    err: np.ndarray        # bool, error frame
    rtr: np.ndarray        # bool, remote frame
    nbytes: np.ndarray     # int64, payload bytes
    data: np.ndarray       # uint8 [N, 8]
    first_channel: object  # the first frame's channel (the outputs carry it)

    def __len__(self) -> int:
        return int(self.t.size)

    def rows(self, a: int, b: int) -> "FrameArrays":
        """Frames ``a`` to ``b`` (views, not copies)."""
        return FrameArrays(self.t[a:b], self.fid[a:b], self.ext[a:b], self.err[a:b], self.rtr[a:b], self.nbytes[a:b],
                           self.data[a:b], self.first_channel)

    @classmethod
    def from_messages(cls, messages: Iterable[object]) -> "FrameArrays":
        """From python-can messages (the reader path for formats without a numpy parser)."""
        t, fid, ext, err, rtr, nb, rows = [], [], [], [], [], [], []
        first: list[object] = []
        for m in messages:
            if not first:
                first.append(m.channel)  # type: ignore[attr-defined]
            t.append(m.timestamp)  # type: ignore[attr-defined]
            fid.append(m.arbitration_id)  # type: ignore[attr-defined]
            ext.append(m.is_extended_id)  # type: ignore[attr-defined]
            err.append(m.is_error_frame)  # type: ignore[attr-defined]
            rtr.append(m.is_remote_frame)  # type: ignore[attr-defined]
            d = bytes(m.data[:8])  # type: ignore[attr-defined]
            nb.append(len(m.data))  # type: ignore[attr-defined]
            rows.append(d.ljust(8, b"\0"))
        n = len(t)
        data = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(n, 8) if n else np.zeros((0, 8), np.uint8)
        return cls(
            np.asarray(t, dtype=np.float64), np.asarray(fid, dtype=np.int64), np.asarray(ext, dtype=bool),
            np.asarray(err, dtype=bool), np.asarray(rtr, dtype=bool), np.asarray(nb, dtype=np.int64),
            data.copy(), first[0] if first else None,
        )
