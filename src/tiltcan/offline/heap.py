"""The batch engine's heap: freed arrays kept for the next ones instead of returned to the kernel.

The engine allocates and frees many arrays of 0.1-40 MB per log. glibc's malloc hands
the larger ones to ``mmap`` and back with ``munmap``, so every new array starts on fresh
pages, each a minor fault on first touch: on a 300 s log (900,000 frames) ~96,000 faults,
a third of the run's CPU time in the kernel. With the thresholds below the arrays come
from the heap and freed memory stays there for the next: 0.36 -> 0.24 s of system time on
that log, the same output. The peak resident memory does not change (the pages are reused,
not added); what changes is that it is not handed back until the process ends.

Only glibc has ``mallopt``; elsewhere this does nothing.
"""

from __future__ import annotations

import os

M_TRIM_THRESHOLD = -1   # glibc's malloc.h: free memory at the heap's top kept up to this
M_TOP_PAD = -2          # extra bytes asked of the kernel each time the heap grows
M_MMAP_THRESHOLD = -3   # blocks at least this large come from mmap (fixed: no longer adapted)

TRIM_BYTES = 1 << 30
PAD_BYTES = 64 << 20
MMAP_BYTES = 256 << 20  # a 300 s log's largest arrays are ~40 MB


def return_freed_memory() -> bool:
    """The opposite, for a process that keeps a few large results and frees many blocks on
    the way (``evaluate``): every block of 128 KiB or more from ``mmap`` and back to the
    kernel when freed (glibc otherwise raises that threshold after the first such free, and
    the freed blocks then stay in the heap). False where the C library is not glibc."""
    return _mallopt(((M_MMAP_THRESHOLD, 128 << 10),))


def keep_freed_memory() -> bool:
    """Set glibc's thresholds for this process (and the workers it forks); False where
    the C library is not glibc or refuses them."""
    return _mallopt(((M_MMAP_THRESHOLD, MMAP_BYTES), (M_TRIM_THRESHOLD, TRIM_BYTES), (M_TOP_PAD, PAD_BYTES)))


def _mallopt(settings: tuple[tuple[int, int], ...]) -> bool:
    try:
        if not os.confstr("CS_GNU_LIBC_VERSION"):
            return False
    except (ValueError, OSError):
        return False
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    return all(mallopt(param, value) == 1 for param, value in settings)
