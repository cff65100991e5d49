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
