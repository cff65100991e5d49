"""CPU time of the machine the bus runs on, read from outside it.

Inside the UML guest a process's CPU time cannot be measured: the guest's scheduler
clock counts whole 10 ms jiffies, so a process that wakes on a 10 ms timer, as the
daemon does, is charged by the phase of its wake-ups against the tick. (Measured: a
loop busy 3 ms of every 10 was charged 0.84-0.94 s over 2 s, 42-47 % for 30 %; the
daemon's charge over the same 8 s replay ranged from 0.11 to 4.6 s between runs.) The
host's clock is not tick-bound: it sees every host process the guest runs on (the UML
kernel and one process per guest address space) in nanoseconds (/proc/PID/schedstat).

So the tier measures a guest process's CPU as a difference: the guest's whole host CPU
over a phase with the process running, minus the same phase with it stopped. The
sampler reads the guest's host CPU every ``every_s`` from a thread of the test process
while the guest runs a script, on the wall clock the guest's ``mark`` uses.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

PROC = Path("/proc")


def _session(pid: str) -> int | None:
    try:
        stat = (PROC / pid / "stat").read_text()
    except OSError:
        return None
    return int(stat[stat.rindex(")") + 2:].split()[3])  # field 6: session id


def _runtime_s(pid: str) -> float | None:
    try:
        return int((PROC / pid / "schedstat").read_text().split()[0]) / 1e9
    except (OSError, ValueError, IndexError):
        return None


class SessionCpu:
    """Accumulated host CPU seconds of every process in one session (the UML guest's).

    Processes come and go with the guest's; each one's time is added as it grows, so one
    that exits keeps what it used up to the last reading."""

    def __init__(self, sid: int) -> None:
        self.sid = sid
        self.last: dict[str, float] = {}
        self.total = 0.0
        self._scan_at = -1.0
        self.members: list[str] = []

    def __call__(self) -> float:
        now = time.monotonic()
        if now - self._scan_at > 0.5:  # new guest processes are new host processes
            self.members = [p for p in os.listdir(PROC) if p.isdigit() and _session(p) == self.sid]
            self._scan_at = now
        for pid in self.members:
            rt = _runtime_s(pid)
            if rt is not None:
                self.total += max(0.0, rt - self.last.get(pid, 0.0))
                self.last[pid] = rt
        return self.total


def system_cpu() -> float:
    """The whole machine's busy CPU seconds (/proc/stat): for native vcan, where the bus's
    processes are this machine's own."""
    fields = [int(x) for x in (PROC / "stat").read_text().splitlines()[0].split()[1:]]
    busy = sum(fields[:8]) - fields[3] - fields[4]  # user..steal, less idle and iowait
    return busy / os.sysconf("SC_CLK_TCK")


class CpuSampler:
    """Reads ``read()`` every ``every_s`` on a thread: (wall time, CPU seconds) pairs."""

    def __init__(self, read: Callable[[], float], every_s: float = 0.05) -> None:
        self.read = read
        self.every_s = every_s
        self.samples: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="host-cpu", daemon=True)

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.samples.append((time.time(), self.read()))
            self._stop.wait(self.every_s)

    def __enter__(self) -> "CpuSampler":
        self.read()  # first scan: the processes already there count from now
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def between(self, t0: float, t1: float) -> float:
        """CPU seconds used from wall time t0 to t1 (linear between samples)."""
        t = np.array([s[0] for s in self.samples])
        c = np.array([s[1] for s in self.samples])
        if t.size < 2 or t0 < t[0] or t1 > t[-1]:
            raise ValueError(f"CPU samples cover {t[:1]}..{t[-1:]}, not {t0}..{t1}")
        return float(np.interp(t1, t, c) - np.interp(t0, t, c))


def sampler_for(can_env) -> CpuSampler:
    """The guest's host CPU (UML), or the machine's (native vcan)."""
    proc = getattr(can_env, "proc", None)
    if proc is not None:
        return CpuSampler(SessionCpu(os.getsid(proc.pid)))
    return CpuSampler(system_cpu)
