"""Cost of the ``adaptive`` estimator (issue 10) per input sample, in microseconds.

    .venv/bin/python benchmarks/bench_adaptive.py [--runs 5]

Three inputs at 1 kHz each (the synthetic rider-lean events of bench_estimation).
Reports the median of ``--runs`` runs of: the adaptive estimator alone (nonlinear
pendulum model per gyro sample, innovation-adaptive Kalman update at <= 50 Hz),
charged to every input sample (pendulum + gyro + accel) and to its own inputs;
and the whole bank with ``primary = "adaptive"`` (which also runs every other
estimator). Budget of the issue: <= 20 us per input sample for the primary's step.
Also a still hold (70 s at 7.5 deg, accelerometer calibrated): the still fusion's worst
case, its Hann-tapered mean over the full 600-block window every 0.1 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from bench_estimation import bench_bank, events  # noqa: E402

from tiltcan.estimation import EstimationSettings  # noqa: E402
from tiltcan.estimation.adaptive import AdaptiveTilt  # noqa: E402
from tiltcan.estimation.settings import AccelSettings  # noqa: E402

import numpy as np  # noqa: E402


def still_events(seconds: float = 70.0, seed: int = 1) -> list[tuple[float, int, float, float]]:
    """A still hold at 7.5 deg: quantised pendulum, biased noisy gyro, noisy accelerometer, 1 kHz each."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 1000)
    t = np.arange(n) / 1000.0
    th = math.radians(7.5)
    out = [(float(a), 0, float(round(7.5 / 0.088) * 0.088), 0.0) for a in t]
    out += [(float(a) + 0.0003, 1, float(g), 0.0) for a, g in zip(t, 0.4 + rng.normal(0, 0.11, n))]
    ax = 9.81 * math.sin(th) + 0.03 + rng.normal(0, 0.034, n)
    ay = 9.81 * math.cos(th) - 0.02 + rng.normal(0, 0.034, n)
    out += [(float(a) + 0.0006, 2, float(x), float(y)) for a, x, y in zip(t, ax, ay)]
    out.sort(key=lambda e: e[0])
    return out


def bench_adaptive(settings: EstimationSettings, evs) -> tuple[float, float]:
    a = AdaptiveTilt(settings.adaptive, settings.pendulum, settings.still, settings.accel)
    on_p, on_g, on_a = a.on_pendulum, a.on_gyro, a.on_accel
    own = sum(1 for e in evs if e[1] in (0, 1))
    t0 = time.perf_counter()
    prev_g = -1.0
    for t, kind, x, _ in evs:
        if kind == 0:
            on_p(t, x)
        elif kind == 1:
            on_g(t, x, t - prev_g > 0.05)
            prev_g = t
        else:
            on_a(x, _)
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
    still = still_events()
    sc = dataclasses.replace(s, accel=AccelSettings(offset_x=0.03, offset_y=-0.02, offset_x_sigma=2e-4,
                                                    offset_y_sigma=4e-4, calibrated=True))
    still_runs = [bench_adaptive(sc, still) for _ in range(max(args.runs // 2, 1))]
    still_input = statistics.median(r[0] for r in still_runs)
    print(f"adaptive, 3 inputs x 1 kHz, median of {args.runs} runs (us):")
    print(f"  adaptive alone, per input sample          {per_input:6.2f}")
    print(f"  adaptive alone, per pendulum/gyro sample  {per_own:6.2f}")
    print(f"  whole bank, primary = adaptive            {bank:6.2f}   (budget 20)")
    print(f"  adaptive alone, 70 s still hold, per input sample  {still_input:6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
