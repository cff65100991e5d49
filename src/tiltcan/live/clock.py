"""Clocks for the live loop: the real one and the protocol tests replace.

The loop schedules on the monotonic clock. Frames carry kernel receive timestamps,
which SocketCAN (and python-can's virtual bus) take from the wall clock
(CLOCK_REALTIME). :class:`TimeBase` maps those timestamps into the monotonic time
base, so the pipeline sees one clock that never steps, even when NTP or an
operator steps the wall clock.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import time
from typing import Callable, Protocol


class Clock(Protocol):
    """What the live loop needs of time. Tests inject a fake one."""

    def monotonic(self) -> float:
        """Seconds on a clock that never steps (the scheduling time base)."""

    def wall(self) -> float:
        """Seconds since the epoch (the time base of kernel frame timestamps)."""

    def sleep_until(self, deadline: float) -> None:
        """Block until ``monotonic() >= deadline`` (returns at once if it already is)."""


class SystemClock:
    """The real clocks: ``time.monotonic`` and ``time.time``.

    ``sleep_until`` is ``time.sleep`` by default: a ``clock_gettime`` for the delay, one
    inside ``time.sleep`` and its ``clock_nanosleep``. With ``absolute`` it is one
    absolute ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` through ctypes and no
    clock read (each is a system call in the UML guest). The daemon sleeps that way on
    SocketCAN only: in-process, where a player thread shares the GIL (the virtual-bus
    tests), a wake-up exactly at the deadline came ahead of the frames due then (351-410
    valid outputs instead of 434-447 in tests/live/test_live_replay.py, three runs each).
    """

    def __init__(self, absolute: bool = False) -> None:
        self.absolute = False
        if absolute:
            self.use_absolute_sleep()

    def use_absolute_sleep(self) -> bool:
        """Sleep with an absolute clock_nanosleep from now on; False where glibc lacks it."""
        self.absolute = _NANOSLEEP is not None
        return self.absolute

    def monotonic(self) -> float:
        return time.monotonic()

    def wall(self) -> float:
        return time.time()

    def sleep_until(self, deadline: float) -> None:
        if self.absolute:
            if deadline > 0:  # -inf, nan: no sleep; an EINTR returns early (the loop re-checks)
                sec = math.floor(deadline)
                _NANOSLEEP(_CLOCK_MONOTONIC, _TIMER_ABSTIME, ctypes.byref(_Timespec(sec, int((deadline - sec) * 1e9))), None)
            return
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


_CLOCK_MONOTONIC = 1  # linux/time.h; time.monotonic() reads this clock on Linux
_TIMER_ABSTIME = 1


def _nanosleep() -> Callable[..., int] | None:
    if time.get_clock_info("monotonic").implementation != "clock_gettime(CLOCK_MONOTONIC)":
        return None
    try:
        fn = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").clock_nanosleep
    except (OSError, AttributeError):
        return None
    fn.restype = ctypes.c_int
    return fn


_NANOSLEEP = _nanosleep()


OFFSET_NOISE_S = 0.0005  # read jitter tolerated before the wall - monotonic offset moves


class TimeBase:
    """Maps frame timestamps (wall-clock base) onto the monotonic clock.

    The offset wall - monotonic is re-sampled on every :meth:`update`, so NTP slewing
    and wall-clock steps are followed at once; differences between frames stamped in
    the same batch are kept exactly (the estimators' dt). A frame whose mapped time
    is in the future or older than ``max_age_s`` (a step between the kernel stamping
    it and the loop reading it, or an interface whose timestamps are not in the
    wall-clock base) gets the receive time instead and is counted in ``fixups``.
    """

    def __init__(self, clock: Clock, max_age_s: float = 1.0, future_s: float = 0.002) -> None:
        self._clock = clock
        self._max_age = max_age_s
        self._future = future_s
        self.offset = clock.wall() - clock.monotonic()
        self.now = 0.0
        self.fixups = 0
        self.resamples = 0
        self._last_stamp = -math.inf
        self.update()

    def set_now(self, now: float) -> None:
        """The loop's own clock read of this wake-up (no clock read here); the offset is
        re-sampled by :meth:`update` once per status interval, and at once when a stamp
        shows the wall clock stepped (see :meth:`to_monotonic`)."""
        self.now = now

    def update(self) -> float:
        """Sample the clocks; returns the monotonic now.

        The wall clock is read between two monotonic reads, and the offset moves only
        when the sample is more than ``OFFSET_NOISE_S`` away: a preemption between the
        reads (milliseconds on a slow or virtual CPU) must not shift the mapped times,
        or frames of one sensor could seem to go back in time; NTP slewing (at most
        0.5 ms/s) and wall-clock steps still show at once.
        """
        clock = self._clock
        before = clock.monotonic()
        wall = clock.wall()
        after = clock.monotonic()
        sample = wall - 0.5 * (before + after)
        if after - before < OFFSET_NOISE_S and abs(sample - self.offset) > OFFSET_NOISE_S:
            self.offset = sample
        self.now = after
        self.resamples += 1
        return after

    def to_monotonic(self, stamp: float) -> float:
        """A frame timestamp (wall-clock base) in the monotonic base."""
        mapped = stamp - self.offset
        now = self.now
        if stamp < self._last_stamp:
            # one socket's stamps never go back: the wall clock was stepped back
            now = self.update()
            mapped = stamp - self.offset
        self._last_stamp = stamp
        if mapped > now + self._future:
            # Frames kept arriving while a long drain ran: 'now' is stale, not the stamp.
            # Giving this frame the stale 'now' could put it before a frame of the same
            # input mapped a moment ago (then rejected as "timestamp went back").
            now = self.update()
            mapped = stamp - self.offset
        if mapped > now + self._future or mapped < now - self._max_age:
            self.fixups += 1
            return now
        return mapped
