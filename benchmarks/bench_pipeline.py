"""Pipeline cost per input frame (decode + E2E + store + estimators + outputs), in µs.

Runs a simulated log (three sensors at 1 kHz plus the potentiometer) through the same
``run_frames`` loop ``tiltcan process`` uses; the figure is wall time over input frames,
best of several repeats. Prints one line per primary estimator.
"""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from tiltcan.config import load_settings  # noqa: E402
from tiltcan.logs import run_frames  # noqa: E402
from tiltcan.pipeline import Pipeline  # noqa: E402
from tiltcan.sim import simulate  # noqa: E402
from tiltcan.sim.logwriter import iter_frames  # noqa: E402

REPEATS = 3
SECONDS = 5.0


def bench(frames, primary: str) -> float:
    best = float("inf")
    for _ in range(REPEATS):
        pipeline = Pipeline(load_settings(overrides={"estimation.primary": primary}))
        t0 = time.perf_counter()
        for _ in run_frames(pipeline, frames):
            pass
        best = min(best, time.perf_counter() - t0)
    return best / len(frames) * 1e6


def main() -> None:
    frames = list(iter_frames(simulate("rider-lean", seconds=SECONDS, vibration="ride", seed=1)))
    rate = len(frames) / SECONDS
    print(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(f"input: {len(frames)} frames in {SECONDS:g} s simulated ({rate:.0f} frames/s)")
    for primary in ("kalman", "alg2", "accel"):
        us = bench(frames, primary)
        print(f"pipeline, primary={primary:7s}: {us:6.1f} µs per input frame "
              f"-> {100 * us * rate / 1e6:5.1f} % of one core at this input rate")


if __name__ == "__main__":
    main()
