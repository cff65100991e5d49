"""glibc accepts the batch engine's malloc thresholds (``mallopt`` returns 0 for a parameter
or value it refuses, and the defaults then stay in place)."""

from __future__ import annotations

import os

import pytest

from tiltcan.offline.heap import keep_freed_memory


def _glibc() -> bool:
    try:
        return bool(os.confstr("CS_GNU_LIBC_VERSION"))
    except (ValueError, OSError):
        return False


@pytest.mark.skipif(not _glibc(), reason="mallopt is glibc's")
def test_glibc_takes_every_threshold() -> None:
    assert keep_freed_memory() is True


_SMAPS_HEAP = r"""
import json, sys
from tiltcan.offline.heap import keep_freed_memory
before = open("/proc/self/smaps").read()
ok = keep_freed_memory()
def heap(text):
    flags, size, inside = None, 0, False
    for line in text.splitlines():
        if line and not line[0].isupper():  # a mapping's header line
            inside = line.rstrip().endswith("[heap]")
            if inside:
                a, b = (int(x, 16) for x in line.split()[0].split("-"))
                size = b - a
        elif inside and line.startswith("VmFlags:"):
            flags = line.split()[1:]
    return flags, size
print(json.dumps([ok, heap(before), heap(open("/proc/self/smaps").read())]))
"""


@pytest.mark.skipif(not _glibc() or not os.path.exists("/proc/self/smaps"), reason="glibc and Linux's smaps")
def test_the_heap_is_grown_and_advised_huge_pages() -> None:
    """In a fresh process (the heap of this one is the test runner's): after
    keep_freed_memory the [heap] mapping is HUGE_BYTES larger at least and carries the
    kernel's 'hg' flag (MADV_HUGEPAGE) in /proc/PID/smaps."""
    import json
    import subprocess
    import sys

    from tiltcan.offline.heap import HUGE_BYTES

    out = subprocess.run([sys.executable, "-c", _SMAPS_HEAP], capture_output=True, text=True, check=True).stdout
    ok, (flags0, size0), (flags1, size1) = json.loads(out)
    assert ok is True
    assert flags0 is not None and "hg" not in flags0
    assert "hg" in flags1 and size1 >= size0 + HUGE_BYTES
