"""Live supervision never delays the fixed-rate loop (issue 9): ``tiltcan run`` in-process
at nominal load (three sensors at 1 kHz over python-can's virtual bus, as
benchmarks/bench_live.py), runs without and with supervision interleaved (every 2 s over
a 4 s window; each window's fit runs in full whether its result is accepted or not), a
fresh daemon each.

Reported per run and as medians: late ticks (DiagLoopOverrun), TiltEstimate's p99
|period - 10 ms|, and each supervision slice's CPU time (the work one output tick does
for an update, after its frames are sent). Met when no run with supervision has a late
tick and the median p99 with supervision is within 0.5 ms of the median without.

    .venv/bin/python benchmarks/bench_supervision.py [--seconds 8] [--pairs 2]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_live import run_once  # noqa: E402

from tiltcan.wire import Codec  # noqa: E402

P99_NOISE_S = 0.0005  # this VM's run-to-run spread of the in-process p99 (docs/benchmarks.md)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="length of each run")
    ap.add_argument("--pairs", type=int, default=2, help="runs without + with supervision, interleaved")
    args = ap.parse_args(argv)
    codec = Codec()
    figures: dict[bool, list[tuple[float, int]]] = {False: [], True: []}
    slices: list[float] = []
    ok = True
    for pair in range(1, args.pairs + 1):
        for on in (False, True):
            print(f"-- pair {pair} of {args.pairs}, supervision {'on' if on else 'off'}")
            _, code, p99, late, cpu = run_once(codec, args.seconds, None, f"bench-sup-{os.getpid()}-{pair}-{on}", on)
            figures[on].append((p99, late))
            slices += cpu
            ok = ok and code == 0
    med = {on: float(np.median([p for p, _ in figures[on]])) for on in figures}
    late = {on: [n for _, n in figures[on]] for on in figures}
    cpu = np.array(slices) * 1e3
    met = max(late[True]) == 0 and med[True] <= med[False] + P99_NOISE_S
    print(f"without supervision: late ticks {late[False]}, TiltEstimate p99 |dev| median {med[False] * 1e3:.3f} ms")
    print(f"with supervision:    late ticks {late[True]}, TiltEstimate p99 |dev| median {med[True] * 1e3:.3f} ms; "
          f"{len(cpu)} slices, CPU median {np.median(cpu):.3f} ms, p99 {np.percentile(cpu, 99):.3f} ms, "
          f"max {cpu.max():.3f} ms")
    print(f"target (no late tick with supervision, p99 within {P99_NOISE_S * 1e3:.1f} ms): {'met' if met else 'NOT met'}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
