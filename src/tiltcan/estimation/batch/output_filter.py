"""Batch form of the optional output FIR (``estimation/output_filter.py``).

The stream pushes the angles held *before* each used sample onto a fixed grid
(every grid time up to the sample's), then reads the FIR over the last ``taps``
grid rows. The grid's times are advanced by repeated addition exactly as the
stream does (a short loop of float additions per used sample); the filtering
itself is one sliding-window product. A jump longer than ``taps`` grid steps
fills the window with the held row, which equals pushing ``taps`` copies of it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from tiltcan.estimation.settings import OutputFilterSettings

Array = NDArray[np.float64]


def fir_taps(settings: OutputFilterSettings) -> Array:
    from scipy.signal import firwin

    cutoff = min(settings.cutoff_hz, 0.99 * 0.5 * settings.rate_hz)
    return firwin(int(settings.taps), cutoff, fs=settings.rate_hz)[::-1].copy()


def filter_held(settings: OutputFilterSettings, used_t: list[float], held_before: Array) -> Array:
    """Filtered angles after each used sample. ``held_before[i]``: the unfiltered angles
    held just before used sample ``i`` (rows), ``used_t[i]`` its time."""
    taps = int(settings.taps)
    dt = 1.0 / settings.rate_hz
    channels = held_before.shape[1]
    counts = np.zeros(len(used_t), dtype=np.int64)
    nxt = math.nan
    for i, t in enumerate(used_t):  # OutputFilter.advance's grid arithmetic
        if nxt != nxt:
            nxt = t
        if t < nxt:
            continue
        ticks = int((t - nxt) / dt) + 1
        counts[i] = min(ticks, taps)
        nxt = nxt + ticks * dt
    rows = np.repeat(np.arange(len(used_t)), counts)
    grid = np.vstack([np.full((taps - 1, channels), np.nan), held_before[rows]])
    out_grid = sliding_window_view(grid, taps, axis=0) @ fir_taps(settings)  # (ticks, channels)
    last = np.cumsum(counts) - 1  # grid row read after each used sample
    out = np.full((len(used_t), channels), np.nan)
    ok = last >= 0
    out[ok] = out_grid[last[ok]]
    return out
