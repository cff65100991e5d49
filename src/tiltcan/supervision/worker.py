"""Entry points of the supervision worker process; imports nothing heavy, so the worker
drops to nice 19 before it imports numpy and scipy for its first job."""

from __future__ import annotations

import os


# glibc's malloc for the worker (read at its exec): numpy's temporaries above 128 kB would
# each be a fresh mmap, page-faulted in and unmapped again; kept in the heap they are reused.
# Page faults are kernel work, which no nice value or scheduling class defers (in the UML
# guest each one is a ptrace round trip), so the worker makes almost none after its first fit.
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": str(1 << 30), "MALLOC_TRIM_THRESHOLD_": str(1 << 30),
              "MALLOC_TOP_PAD_": str(64 << 20)}


def make_idle(tid: int = 0) -> None:
    """SCHED_IDLE for the calling thread (``tid`` 0): it runs only when nothing else
    wants the CPU; nice 19 where that is not allowed."""
    try:
        os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
    except (OSError, AttributeError):
        try:
            os.setpriority(os.PRIO_PROCESS, tid, 19)
        except OSError:
            pass


DUTY = 0.25  # at most this fraction of a CPU for the worker, averaged over ~10 ms slices


class Pacer:
    """Called after every cost evaluation: sleeps so that the worker computes at most
    ``duty`` of the time. A CPU-bound process costs a single-CPU host (and the UML guest,
    whose processes are host processes the host scheduler does not know as idle) wake-up
    latency for everything else, whatever its priority; a paced one leaves the CPU idle
    most of the time. Only the timing changes, never a result."""

    def __init__(self, duty: float = DUTY) -> None:
        import time

        self._time = time
        self.duty = duty
        self._since = time.thread_time()

    def __call__(self) -> None:
        used = self._time.thread_time() - self._since
        if used >= 0.002:
            self._time.sleep(used * (1.0 - self.duty) / self.duty)
            self._since = self._time.thread_time()


def lowest_priority() -> None:
    """The pool's initializer: the worker yields the CPU to the fixed-rate loop."""
    make_idle(0)
    from tiltcan.supervision import update

    update.PACE = Pacer()


def warm_up() -> int:
    """A first job: imports the maths, so the first real update does not pay for it."""
    import tiltcan.supervision.update  # noqa: F401

    return os.getpid()
