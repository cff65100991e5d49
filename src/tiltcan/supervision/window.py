"""What supervision sees: the live estimator's own intermediate signals over a window.

The bank hands every pendulum sample's differentiator outputs (which do not depend on
the supervised parameters) and every bias-corrected gyro sample to a
:class:`Recorder`; :meth:`Recorder.snapshot` copies the last ``window_s`` of them into
a :class:`Window` (plain arrays, a copy the update can keep). Appends are
``array.array`` appends (no numpy call per sample); old samples are dropped in bulk.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_PENDULUM_FIELDS = ("t", "phi", "phi_d", "phi_dd", "g_d", "rate")
_GYRO_FIELDS = ("t", "rate")


@dataclass(frozen=True)
class Window:
    """Samples in (start, end], time-ordered. Pendulum rows: t (s), phi (deg), phi_d
    (deg/s), phi_dd (deg/s^2), g_d (deg/s^2) as Algorithm 3 saw them, rate = the
    bias-corrected gyro rate (deg/s) Algorithm 3 used; gyro rows: t, rate (deg/s, bias-corrected)."""

    start: float
    end: float
    pendulum: dict[str, Array]
    gyro: dict[str, Array]

    @property
    def samples(self) -> int:
        return len(self.pendulum["t"])


class _Columns:
    __slots__ = ("names", "cols", "appenders")

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.cols = [array("d") for _ in names]
        self.appenders = [c.append for c in self.cols]

    def __len__(self) -> int:
        return len(self.cols[0])

    def drop_before(self, t: float) -> None:
        times = np.frombuffer(self.cols[0], dtype=np.float64) if len(self) else np.zeros(0)
        n = int(np.searchsorted(times, t, side="right"))
        del times  # the buffer must not be exported while it is resized
        if n:
            for c in self.cols:
                del c[:n]

    def select(self, start: float, end: float) -> dict[str, Array]:
        if not len(self):
            return {name: np.zeros(0) for name in self.names}
        times = np.frombuffer(self.cols[0], dtype=np.float64)
        i, j = np.searchsorted(times, [start, end], side="right")
        out = {name: np.frombuffer(c, dtype=np.float64)[i:j].copy() for name, c in zip(self.names, self.cols)}
        del times
        return out


class Recorder:
    """Keeps at least ``keep_s`` of samples (the window plus the guard's fresh part)."""

    def __init__(self, keep_s: float) -> None:
        self.keep_s = keep_s
        self._p = _Columns(_PENDULUM_FIELDS)
        self._g = _Columns(_GYRO_FIELDS)
        self._trim_at = -np.inf
        a = self._p.appenders
        self._pa = a
        self._ga = self._g.appenders

    def on_pendulum(self, t: float, phi: float, phi_d: float, phi_dd: float, g_d: float, rate: float) -> None:
        a = self._pa
        a[0](t), a[1](phi), a[2](phi_d), a[3](phi_dd), a[4](g_d), a[5](rate)

    def on_gyro(self, t: float, rate: float) -> None:
        a = self._ga
        a[0](t), a[1](rate)

    def snapshot(self, start: float, end: float) -> Window:
        """The samples in (start, end]; afterwards drops what is older than keep_s before end."""
        w = Window(start, end, self._p.select(start, end), self._g.select(start, end))
        if end - self.keep_s > self._trim_at:
            self._trim_at = end - self.keep_s
            self._p.drop_before(self._trim_at)
            self._g.drop_before(self._trim_at)
        return w
