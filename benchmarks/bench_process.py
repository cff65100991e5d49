"""``tiltcan process`` at fleet scale: real-time factor, frames/s per core, 1 -> 2 jobs, Dask.

    python benchmarks/bench_process.py [--runs N] [--no-dask]

1. Real-time factor of ``tiltcan process`` on a 30 s log of three sensors at 1 kHz
   (90,000 frames), end to end as a user runs it (a fresh ``python -m tiltcan`` process,
   start-up included), pinned to one core, for candump ``.log`` and ``.blf``; median of
   ``--runs``. The streaming engine once, for comparison. Bound 100x, target 1000x.
2. Frames per second per core: the same, and warm (in one process, no start-up).
3. Eight such logs with ``--jobs 1`` and ``--jobs 2`` (bound: jobs 2 <= 0.6 x jobs 1).
4. The same eight logs on a Dask ``LocalCluster`` of two workers (``--dask local -j 2``),
   and the cluster's own start-up and shut-down time.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

SECONDS = 30.0
POT_ID = 0x103
CPU: list[float] = []  # CPU seconds of the last _timed call's child (median)


def _log(tmp: Path) -> tuple[Path, Path, int]:
    from tiltcan.logs import FrameWriter
    from tiltcan.sim import simulate
    from tiltcan.sim.logwriter import iter_frames

    frames = [f for f in iter_frames(simulate("bench", seconds=SECONDS, seed=1)) if f.arbitration_id != POT_ID]
    paths = []
    for suffix in (".log", ".blf"):
        p = tmp / f"bench{suffix}"
        with FrameWriter(p) as w:
            for f in frames:
                w.write(f)
        paths.append(p)
    return paths[0], paths[1], len(frames)


def _cmd(args: list[str], one_core: bool) -> list[str]:
    base = [sys.executable, "-m", "tiltcan", "process", *args, "-q"]
    if one_core and shutil.which("taskset"):
        return ["taskset", "-c", "0", *base]
    return base


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(args: list[str], runs: int, one_core: bool = True) -> float:
    """Median wall time; the median CPU time (user + sys of the child) goes to CPU[-1]."""
    times, cpu = [], []
    for _ in range(runs):
        c0, t0 = _children_cpu(), time.perf_counter()
        subprocess.run(_cmd(args, one_core), check=True, cwd=ROOT)
        times.append(time.perf_counter() - t0)
        cpu.append(_children_cpu() - c0)
    CPU.append(statistics.median(cpu))
    return statistics.median(times)


def _warm(path: Path, runs: int) -> float:
    from tiltcan.config import load_settings
    from tiltcan.offline.engine import process_log_batch

    settings = load_settings()
    out = path.with_name("warm" + path.suffix)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        process_log_batch(path, out, settings)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _cluster_overhead() -> float:
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.submit(sum, [1, 2]).result()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="runs per figure (median), default 3")
    parser.add_argument("--no-dask", action="store_true", help="skip the LocalCluster figures")
    args = parser.parse_args(argv)
    runs = args.runs
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"load average {os.getloadavg()[0]:.1f}; medians of {runs} runs")
    with tempfile.TemporaryDirectory(prefix="tiltcan-bench-") as tmp_s:
        tmp = Path(tmp_s)
        log, blf, frames = _log(tmp)
        print(f"input: {frames} frames, {SECONDS:g} s, three sensors at 1 kHz")
        floor, floor_cpu = [], []
        for _ in range(runs):
            c0, t0 = _children_cpu(), time.perf_counter()
            subprocess.run([sys.executable, "-c", "import numpy, cantools"], check=True)
            floor.append(time.perf_counter() - t0)
            floor_cpu.append(_children_cpu() - c0)
        print(f"0. start-up floor (python -c 'import numpy, cantools'): {statistics.median(floor):.3f} s, "
              f"CPU {statistics.median(floor_cpu):.3f} s")
        for path in (log, blf):
            t = _timed([str(path), "-o", str(tmp / ("out" + path.suffix))], runs)
            c = CPU[-1]
            print(f"1. process {path.suffix:4s} batch, one core, end to end: {t:.3f} s = {SECONDS / t:4.0f}x real time "
                  f"(bound 100x, target 1000x); CPU {c:.3f} s = {SECONDS / c:4.0f}x; "
                  f"{frames / t / 1e3:.0f} k frames/s per core")
        t = _timed([str(log), "-o", str(tmp / "stream.log"), "--engine", "stream"], 1)
        print(f"   process .log  stream, one core, end to end: {t:.3f} s = {SECONDS / t:4.0f}x real time; "
              f"CPU {CPU[-1]:.3f} s (1 run)")
        for path in (log, blf):
            w = _warm(path, runs)
            print(f"2. warm (no start-up) {path.suffix:4s}: {w:.3f} s per log = {SECONDS / w:6.0f}x real time, "
                  f"{frames / w / 1e3:.0f} k frames/s per core")
        fleet = tmp / "fleet"
        fleet.mkdir()
        logs = []
        for i in range(8):
            p = fleet / f"log{i}.log"
            shutil.copyfile(log, p)
            logs.append(str(p))
        j1 = _timed([*logs, "-o", str(tmp / "j1"), "--jobs", "1"], runs, one_core=False)
        j2 = _timed([*logs, "-o", str(tmp / "j2"), "--jobs", "2"], runs, one_core=False)
        print(f"3. 8 logs: --jobs 1 {j1:.2f} s, --jobs 2 {j2:.2f} s: ratio {j2 / j1:.2f} (bound 0.60)")
        if not args.no_dask:
            try:
                overhead = _cluster_overhead()
            except ImportError:
                print("4. skipped: the fleet extra (dask[distributed]) is not installed")
                return
            d = _timed([*logs, "-o", str(tmp / "dask"), "--dask", "local", "--jobs", "2"], 1, one_core=False)
            print(f"4. 8 logs on a LocalCluster of 2 workers: {d:.2f} s (1 run) vs --jobs 2 {j2:.2f} s; "
                  f"cluster start + first task + shut-down alone: {overhead:.2f} s")


if __name__ == "__main__":
    main()
