"""Stall this whole machine in short bursts, as a busy hypervisor does to a VM: to run the
real-bus tier (tests/vcan/) under the conditions CI saw on 2026-12-16 (the guest's floor,
tests/vcan/floor.py, with a period p99 of 32-42 ms and a stall in a third of its periods).

One process per CPU, pinned to it at SCHED_FIFO 50 (above the UML guest's SCHED_FIFO 1,
tests/vcan/canenv.py), spins through the same seeded schedule, so every CPU is taken at
once and the guest cannot move away: bursts of ``--min-ms`` to ``--max-ms`` (uniform),
separated by exponential gaps of mean ``--gap-ms``. The kernel's real-time throttling
(sched_rt_runtime_us) still leaves 5 % of each second to everything else. Needs root.

    sudo python3 benchmarks/stall_host.py --seconds 900 &
    .venv/bin/python -m pytest -m vcan tests/vcan/test_live_load.py -s

Not a benchmark of the project (``make bench`` does not run it).
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import time
from collections.abc import Iterator


def schedule(start: float, seconds: float, gap_s: float, min_s: float, max_s: float,
             seed: int) -> Iterator[tuple[float, float]]:
    """(start, length) of every burst, on the monotonic clock."""
    rng = random.Random(seed)
    t = start
    while t < start + seconds:
        t += rng.expovariate(1.0 / gap_s)
        length = rng.uniform(min_s, max_s)
        yield t, length
        t += length


def _spin(cpu: int, bursts: Iterator[tuple[float, float]]) -> None:
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    for t, length in bursts:
        now = time.monotonic()
        if t > now:
            time.sleep(t - now)
        while time.monotonic() < t + length:
            pass


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--gap-ms", type=float, default=30.0, help="mean time between bursts")
    ap.add_argument("--min-ms", type=float, default=2.0)
    ap.add_argument("--max-ms", type=float, default=12.0)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    start = time.monotonic() + 0.5
    children = []
    for cpu in sorted(os.sched_getaffinity(0)):
        pid = os.fork()
        if pid == 0:
            try:
                _spin(cpu, schedule(start, a.seconds, a.gap_ms / 1e3, a.min_ms / 1e3, a.max_ms / 1e3, a.seed))
            except PermissionError:
                print("stall_host: SCHED_FIFO refused (run as root)", file=sys.stderr)
                os._exit(1)
            except KeyboardInterrupt:
                pass
            os._exit(0)
        children.append(pid)
    rc = 0
    for pid in children:
        rc |= os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    return 1 if rc else 0


if __name__ == "__main__":
    sys.exit(main())
