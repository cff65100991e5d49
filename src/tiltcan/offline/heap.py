"""The batch engine's heap: freed arrays kept for the next ones instead of returned to the kernel.

The engine allocates and frees many arrays of 0.1-40 MB per log. glibc's malloc hands
the larger ones to ``mmap`` and back with ``munmap``, so every new array starts on fresh
pages, each a minor fault on first touch: on a 300 s log (900,000 frames) ~96,000 faults,
a third of the run's CPU time in the kernel. With the thresholds below the arrays come
from the heap and freed memory stays there for the next: 0.36 -> 0.24 s of system time on
that log, the same output. The peak resident memory does not change (the pages are reused,
not added); what changes is that it is not handed back until the process ends.

The heap is then grown once, ahead of use, and the kernel asked for transparent huge pages
on it (``madvise(MADV_HUGEPAGE)``; the machine's THP mode ``madvise`` or ``always``): a
first touch then maps 2 MiB, not 4 KiB. On the 30 s bench log with speed and yaw rate
17,500 -> 5,000 minor faults, 0.052 -> 0.032 s of system time, 302 -> 267 ms end to end;
the same peak RSS and output.

Only glibc has ``mallopt``; elsewhere this does nothing.
"""

from __future__ import annotations

import mmap
import os

M_TRIM_THRESHOLD = -1   # glibc's malloc.h: free memory at the heap's top kept up to this
M_TOP_PAD = -2          # extra bytes asked of the kernel each time the heap grows
M_MMAP_THRESHOLD = -3   # blocks at least this large come from mmap (fixed: no longer adapted)

TRIM_BYTES = 1 << 30
PAD_BYTES = 64 << 20
MMAP_BYTES = 256 << 20  # a 300 s log's largest arrays are ~40 MB
HUGE_BYTES = 48 << 20   # the heap grown ahead by this (+ PAD_BYTES): a 30 s log's arrays fit


def return_freed_memory() -> bool:
    """The opposite, for a process that keeps a few large results and frees many blocks on
    the way (``evaluate``): every block of 128 KiB or more from ``mmap`` and back to the
    kernel when freed (glibc otherwise raises that threshold after the first such free, and
    the freed blocks then stay in the heap). False where the C library is not glibc."""
    return _mallopt(((M_MMAP_THRESHOLD, 128 << 10),))


def keep_freed_memory() -> bool:
    """Set glibc's thresholds for this process (and the workers it forks), then grow the heap
    and ask for huge pages on it (:func:`advise_huge_heap`); False where the C library is not
    glibc or refuses the thresholds."""
    if not _mallopt(((M_MMAP_THRESHOLD, MMAP_BYTES), (M_TRIM_THRESHOLD, TRIM_BYTES), (M_TOP_PAD, PAD_BYTES))):
        return False
    advise_huge_heap()
    return True


def advise_huge_heap(grow: int = HUGE_BYTES) -> bool:
    """Grow the heap by ``grow`` bytes (address space only: pages come when first touched;
    the trim threshold keeps it) and ``madvise(MADV_HUGEPAGE)`` the whole heap, so that the
    arrays placed there fault in 2 MiB pages. A forked worker inherits the advice. False
    where there is no [heap] in /proc/self/maps, no MADV_HUGEPAGE, or the kernel refuses."""
    advice = getattr(mmap, "MADV_HUGEPAGE", None)
    if advice is None:
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None)
        malloc, free, madvise = libc.malloc, libc.free, libc.madvise
    except (OSError, AttributeError):
        return False
    malloc.restype = ctypes.c_void_p
    malloc.argtypes = [ctypes.c_size_t]
    free.argtypes = [ctypes.c_void_p]
    madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    free(malloc(grow))  # below M_MMAP_THRESHOLD: from the heap, which grows by it and the pad
    try:
        with open("/proc/self/maps", encoding="ascii") as maps:
            heap = next((ln.split()[0] for ln in maps if ln.rstrip().endswith("[heap]")), None)
    except OSError:
        return False
    if heap is None:
        return False
    start, end = (int(x, 16) for x in heap.split("-"))
    return madvise(start, end - start, advice) == 0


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
