"""Entry points of the supervision worker process; imports nothing heavy, so the worker
drops to nice 19 before it imports numpy and scipy for its first job."""

from __future__ import annotations

import os


def lowest_priority() -> None:
    """The pool's initializer: the worker yields the CPU to the fixed-rate loop."""
    try:
        os.nice(19)
    except OSError:
        pass


def warm_up() -> int:
    """A first job: imports the maths, so the first real update does not pay for it."""
    import tiltcan.supervision.update  # noqa: F401

    return os.getpid()
