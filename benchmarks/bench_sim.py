"""Simulator speed: x real time for the 'bench' scenario (every sensor at 1 kHz, ride vibration).

Plain script: ``python benchmarks/bench_sim.py [SECONDS]``. Prints the physics +
sensor speed (simulate()) and the end-to-end speed including encoding and
writing a candump .log with python-can.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from tiltcan.sim import simulate  # noqa: E402
from tiltcan.sim.logwriter import write_log  # noqa: E402


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    simulate("bench", seconds=2.0)  # warm-up (imports, caches)
    t0 = time.perf_counter()
    result = simulate("bench", seconds=seconds)
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        summary = write_log(result, Path(tmp) / "bench.log")
    t2 = time.perf_counter()
    frames = summary.total
    print(f"bench_sim: {seconds:g} s simulated, 4 inputs at 1 kHz, {frames} frames")
    print(f"bench_sim: simulate()            {t1 - t0:7.3f} s  {seconds / (t1 - t0):7.1f} x real time")
    print(f"bench_sim: encode + write .log   {t2 - t1:7.3f} s  {frames / (t2 - t1) / 1e3:7.1f} kframes/s")
    print(f"bench_sim: end to end            {t2 - t0:7.3f} s  {seconds / (t2 - t0):7.1f} x real time")


if __name__ == "__main__":
    main()
