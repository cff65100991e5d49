"""Cost of the ``adaptive`` estimator (issue 10) per input sample, in microseconds.

    .venv/bin/python benchmarks/bench_adaptive.py [--runs 5]

Three inputs at 1 kHz each (the synthetic rider-lean events of bench_estimation).
Reports the median of ``--runs`` runs of: the adaptive estimator alone (nonlinear
pendulum model per gyro sample, innovation-adaptive Kalman update at <= 50 Hz),
charged to every input sample (pendulum + gyro + accel) and to its own inputs;
and the whole bank with ``primary = "adaptive"`` (which also runs every other
estimator). Budget of the issue: <= 20 us per input sample for the primary's step.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from bench_estimation import bench_bank, events  # noqa: E402

from tiltcan.estimation import EstimationSettings  # noqa: E402
from tiltcan.estimation.adaptive import AdaptiveTilt  # noqa: E402


def bench_adaptive(settings: EstimationSettings, evs) -> tuple[float, float]:
    a = AdaptiveTilt(settings.adaptive, settings.pendulum)
    on_p, on_g = a.on_pendulum, a.on_gyro
    own = sum(1 for e in evs if e[1] in (0, 1))
    t0 = time.perf_counter()
    prev_g = -1.0
    for t, kind, x, _ in evs:
        if kind == 0:
            on_p(t, x)
        elif kind == 1:
            on_g(t, x, t - prev_g > 0.05)
            prev_g = t
    dt = time.perf_counter() - t0
    return dt / len(evs) * 1e6, dt / own * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)
    evs = events()
    s = dataclasses.replace(EstimationSettings(), primary="adaptive")
    runs = [bench_adaptive(s, evs) for _ in range(args.runs)]
    per_input = statistics.median(r[0] for r in runs)
    per_own = statistics.median(r[1] for r in runs)
    bank = statistics.median(bench_bank(s, evs, repeat=1) for _ in range(args.runs))
    print(f"adaptive, 3 inputs x 1 kHz, median of {args.runs} runs (us):")
    print(f"  adaptive alone, per input sample          {per_input:6.2f}")
    print(f"  adaptive alone, per pendulum/gyro sample  {per_own:6.2f}")
    print(f"  whole bank, primary = adaptive            {bank:6.2f}   (budget 20)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
