"""Optional output filter: the paper's 50th-order (51-tap) 20 Hz FIR low-pass, streaming.

The paper filters every result with a 50th-order FIR at 20 Hz. Here the angle
outputs are resampled (zero-order hold of the latest value) onto a fixed grid
of ``rate_hz`` and filtered there; ``scipy.signal.firwin`` designs the taps
(Hamming window). The filter is linear-phase: its group delay is
``(taps - 1) / 2`` grid samples -- 25 samples = 25 ms at 1 kHz for the paper's
51 taps -- which is why it is off by default: a 25 ms delay on a tilt rate of
20 deg/s is a 0.5 deg error.

Cost: one numpy dot of ``taps`` x channels per grid tick (a doubled ring buffer
keeps the window contiguous). A long gap in time is filled in O(taps), not per
tick. A channel that is nan anywhere in its window reads nan.
"""

from __future__ import annotations

import math

import numpy as np

from tiltcan.estimation.settings import OutputFilterSettings


class OutputFilter:
    def __init__(self, settings: OutputFilterSettings, channels: int) -> None:
        self.settings = settings
        self._taps = int(settings.taps)
        nyquist = 0.5 * settings.rate_hz
        cutoff = min(settings.cutoff_hz, 0.99 * nyquist)
        from scipy.signal import firwin  # only when the FIR is switched on
        self._h = firwin(self._taps, cutoff, fs=settings.rate_hz)[::-1].copy()  # reversed: dot with oldest-first window
        self._dt = 1.0 / settings.rate_hz
        self._buf = np.full((2 * self._taps, channels), math.nan)
        self._i = 0
        self._next = math.nan  # next grid time
        self.out = [math.nan] * channels

    def _push(self, held: list[float]) -> None:
        taps, i = self._taps, self._i
        self._buf[i] = held
        self._buf[i + taps] = held
        self._i = i = (i + 1) % taps
        self.out = (self._h @ self._buf[i:i + taps]).tolist()

    def advance(self, t: float, held: list[float]) -> None:
        """Run every grid tick up to and including ``t`` on the held values (before they change)."""
        nxt = self._next
        if nxt != nxt:  # first call: start the grid here
            self._next = t
            nxt = t
        if t < nxt:
            return
        ticks = int((t - nxt) / self._dt) + 1
        if ticks > self._taps:  # a long gap: the window is all the held value
            self._buf[:] = held
            self.out = (self._h @ self._buf[: self._taps]).tolist()
            self._next = nxt + ticks * self._dt
            return
        for _ in range(ticks):
            self._push(held)
        self._next = nxt + ticks * self._dt
