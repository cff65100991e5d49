"""What a wake-up costs: the pipeline fed in batches with a sleep between them.

The live loop wakes every 10 ms, handles the ~30 frames received meanwhile and
sleeps again. This runs the same pipeline (feed, then one output tick per batch)
on the same frames back to back, and in batches of 30 and 300 frames with
sleeps of 0.1, 1 and 10 ms between them, and reports the thread's CPU time per
input frame and the extra CPU each wake-up costs. On this VM a wake-up after
10 ms of sleep costs 250-400 us of extra CPU (the run-to-run spread is large),
however little work follows it, so at 100 wake-ups per second the wake-ups, not
the frames, are most of the daemon's CPU (docs/benchmarks.md).

    .venv/bin/python benchmarks/bench_wakeups.py
"""

from __future__ import annotations

import statistics
import time

from tiltcan.config import load_settings
from tiltcan.pipeline import Pipeline
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames

FRAMES = 9000  # per measurement


def cpu_per_frame(frames, batch: int, sleep_s: float) -> float:
    """Thread CPU per frame (us), feeding ``batch`` frames (and one tick) per wake-up."""
    pipeline = Pipeline(load_settings())
    t0 = time.thread_time()
    for i in range(0, FRAMES, batch):
        chunk = frames[i:i + batch]
        for msg in chunk:
            pipeline.feed(msg)
        pipeline.tick(chunk[-1].timestamp)
        if sleep_s:
            time.sleep(sleep_s)
    return (time.thread_time() - t0) / FRAMES * 1e6


def main() -> int:
    pot = 0x103
    frames = [m for m in iter_frames(simulate("bench", seconds=4.0, seed=3)) if m.arbitration_id != pot]
    hot = statistics.median(cpu_per_frame(frames, 30, 0.0) for _ in range(3))
    print(f"back to back: {hot:6.1f} us per frame")
    for batch in (30, 300):
        for sleep_s in (0.0001, 0.001, 0.01):
            us = statistics.median(cpu_per_frame(frames, batch, sleep_s) for _ in range(3))
            print(f"{batch:4d} frames per wake-up, {sleep_s * 1e3:5.1f} ms asleep: {us:6.1f} us per frame, "
                  f"+{(us - hot) * batch:5.0f} us of CPU per wake-up")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
