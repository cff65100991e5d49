"""``tiltcan process`` at fleet scale: real-time factor, frames/s per core, 1 -> 2 jobs, Dask.

    python benchmarks/bench_process.py [--runs N] [--no-dask] [--fleet-seconds S] [--set KEY=VALUE ...]

``--vehicle`` adds VehicleSpeed (50 Hz) and YawRate (100 Hz) frames to every log: turn
compensation runs (``estimation.turn.enabled = "auto"``, the default).
1. Real-time factor of ``tiltcan process`` on a 30 s log of three sensors at 1 kHz
   (90,000 frames), end to end as a user runs it (a fresh ``tiltcan`` process, the installed script,
   start-up included), pinned to one core, for candump ``.log`` and ``.blf``; median of
   ``--runs``, wall and CPU (user + sys of the child). Measured with the package's
   bytecode compiled, as an installed wheel has it (``compileall`` into the tree's
   ``__pycache__``, which git ignores); once without it as well (this environment sets
   PYTHONDONTWRITEBYTECODE, so an editable tree otherwise compiles ~60 modules per run).
   The streaming engine once, for comparison. Bound 100x, target 1000x.
2. Frames per second per core: the same, and warm (in one process, no start-up).
3. Eight such logs with ``--jobs 1`` and ``--jobs 2``, interleaved in pairs; the median of
   the pairs' ratios (bound: jobs 2 <= 0.6 x jobs 1). Needs an idle second core. Then the
   same with eight fleet-sized logs of ``--fleet-seconds`` (default 300 s, 1.2 M frames
   each): with 30 s logs the ~0.2 s start-up, paid once either way, is worth more than
   two logs' work, which bounds the ratio below by ~0.6 whatever the scaling.
4. The same eight logs on a Dask ``LocalCluster`` of two workers (``--dask local -j 2``),
   and the cluster's own start-up and shut-down time.

Prints markdown table rows for docs/benchmarks.md, with the load average before and after.
``--set`` passes settings to every run (e.g. ``--set estimation.primary=kalman``, the default
primary before issue 10 made it ``adaptive``).
"""

from __future__ import annotations

import argparse
import compileall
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
PACKAGE = ROOT / "src" / "tiltcan"
sys.path.insert(0, str(ROOT / "src"))

SECONDS = 30.0
POT_ID = 0x103


VEHICLE_IDS = (0x104, 0x105)  # VehicleSpeed 50 Hz, YawRate 100 Hz
VEHICLE = False  # --vehicle: the log carries them too (turn compensation on under the default auto)


def _log(tmp: Path, seconds: float = SECONDS, blf: bool = True) -> tuple[Path, Path | None, int]:
    from tiltcan.logs import FrameWriter
    from tiltcan.sim import simulate
    from tiltcan.sim.logwriter import iter_frames

    frames = [f for f in iter_frames(simulate("bench", seconds=seconds, seed=1)) if f.arbitration_id != POT_ID]
    if VEHICLE:  # the `turn` scenario's speed and yaw rate over the same span, merged by time
        frames += [f for f in iter_frames(simulate("turn", seconds=seconds, seed=1))
                   if f.arbitration_id in VEHICLE_IDS]
        frames.sort(key=lambda f: f.timestamp)
    paths = []
    for suffix in (".log", ".blf") if blf else (".log",):
        p = tmp / f"bench{seconds:g}s{suffix}"
        with FrameWriter(p) as w:
            for f in frames:
                w.write(f)
        paths.append(p)
    return paths[0], paths[1] if blf else None, len(frames)


SETTINGS: list[str] = []  # --set KEY=VALUE, passed to every run
# what users run: the installed ``tiltcan`` script beside this Python (``python -m tiltcan`` without it)
_SCRIPT = Path(sys.executable).with_name("tiltcan")
TILTCAN = [str(_SCRIPT)] if _SCRIPT.is_file() else [sys.executable, "-m", "tiltcan"]


def _cmd(args: list[str], one_core: bool) -> list[str]:
    base = [*TILTCAN, "process", *args, "-q"]
    for item in SETTINGS:
        base += ["--set", item]
    if one_core and shutil.which("taskset"):
        return ["taskset", "-c", "0", *base]
    return base


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _once(args: list[str], one_core: bool) -> tuple[float, float]:
    """(wall, CPU) seconds of one fresh ``tiltcan process`` run."""
    c0, t0 = _children_cpu(), time.perf_counter()
    subprocess.run(_cmd(args, one_core), check=True, cwd=ROOT)
    return time.perf_counter() - t0, _children_cpu() - c0


def _timed(args: list[str], runs: int, one_core: bool = True) -> tuple[float, float]:
    """Median wall and median CPU seconds over ``runs`` (one unmeasured warm-up first)."""
    _once(args, one_core)
    got = [_once(args, one_core) for _ in range(runs)]
    return statistics.median(g[0] for g in got), statistics.median(g[1] for g in got)


def _warm(path: Path, runs: int) -> float:
    from tiltcan.config import load_settings
    from tiltcan.offline.engine import process_log_batch

    settings = load_settings(overrides=dict(item.split("=", 1) for item in SETTINGS) or None)
    out = path.with_name("warm" + path.suffix)
    process_log_batch(path, out, settings)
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


def _bytecode(compiled: bool) -> None:
    """The package's ``__pycache__``: compiled (as installed) or removed (source each run)."""
    for cache in PACKAGE.rglob("__pycache__"):
        shutil.rmtree(cache, ignore_errors=True)
    if compiled:
        compileall.compile_dir(str(PACKAGE), quiet=1)


def _rt(label: str, wall: float, cpu: float, frames: int) -> str:
    return (f"| {label} | {wall * 1e3:.0f} ms wall = **{SECONDS / wall:.0f}x** real time; "
            f"CPU {cpu * 1e3:.0f} ms = {SECONDS / cpu:.0f}x | {frames / wall / 1e3:.0f} k frames/s per core |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="runs per figure (median), default 5")
    parser.add_argument("--no-dask", action="store_true", help="skip the LocalCluster figures")
    parser.add_argument("--fleet-seconds", type=float, default=300.0,
                        help="length of each of the 8 fleet-sized logs for the jobs 1 vs 2 figure (0: skip), default 300")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a setting for every run, e.g. estimation.primary=kalman (repeatable)")
    parser.add_argument("--vehicle", action="store_true",
                        help="VehicleSpeed and YawRate frames in every log (the turn scenario's): turn compensation")
    args = parser.parse_args(argv)
    SETTINGS[:] = args.set
    global VEHICLE
    VEHICLE = args.vehicle
    runs = args.runs
    had_cache = any(PACKAGE.rglob("__pycache__"))
    load0 = os.getloadavg()
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}; load average {load0[0]:.1f} {load0[1]:.1f}; medians of {runs} runs"
          + (f"; settings {' '.join(SETTINGS)}" if SETTINGS else "; default settings"))
    try:
        with tempfile.TemporaryDirectory(prefix="tiltcan-bench-") as tmp_s:
            tmp = Path(tmp_s)
            log, blf, frames = _log(tmp)
            print(f"input: {frames} frames, {SECONDS:g} s, three sensors at 1 kHz"
                  + (", VehicleSpeed 50 Hz, YawRate 100 Hz\n" if VEHICLE else "\n"))
            print("| figure (one core, taskset -c 0, end to end incl. start-up) | median | frames/s |")
            print("|---|---|---|")
            floor = [_once_floor() for _ in range(runs)]
            print(f"| start-up floor, `python -c 'import numpy'` | {statistics.median(f[0] for f in floor) * 1e3:.0f}"
                  f" ms wall, CPU {statistics.median(f[1] for f in floor) * 1e3:.0f} ms | - |")
            _bytecode(compiled=False)
            wall, cpu = _timed([str(log), "-o", str(tmp / "out.log")], runs)
            print(_rt("`process` .log, batch, *without* bytecode (source compiled every run)", wall, cpu, frames))
            _bytecode(compiled=True)
            for path in (log, blf):
                wall, cpu = _timed([str(path), "-o", str(tmp / ("out" + path.suffix))], runs)
                print(_rt(f"`process` {path.suffix}, batch, bytecode compiled (as installed)", wall, cpu, frames))
            wall, cpu = _once([str(log), "-o", str(tmp / "stream.log"), "--engine", "stream"], True)
            print(_rt("`process` .log, streaming engine (1 run)", wall, cpu, frames))
            for path in (log, blf):
                w = _warm(path, runs)
                print(f"| warm, one process, no start-up, {path.suffix} | {w * 1e3:.0f} ms = {SECONDS / w:.0f}x | "
                      f"{frames / w / 1e3:.0f} k frames/s per core |")
            _fleet(tmp, log, runs, args.no_dask)
            if args.fleet_seconds > 0:
                long_log, _, long_frames = _log(tmp, args.fleet_seconds, blf=False)
                _scaling(tmp / "long", long_log, max(3, runs // 2), f"8 logs of {args.fleet_seconds:g} s "
                         f"({long_frames / 1e6:.1f} M frames each)")
    finally:
        _bytecode(compiled=had_cache)
    load1 = os.getloadavg()
    print(f"\nload average after: {load1[0]:.1f} {load1[1]:.1f}")


def _once_floor() -> tuple[float, float]:
    c0, t0 = _children_cpu(), time.perf_counter()
    subprocess.run([sys.executable, "-c", "import numpy"], check=True)
    return time.perf_counter() - t0, _children_cpu() - c0


def _scaling(folder: Path, log: Path, runs: int, label: str) -> tuple[float, list[str]]:
    """8 copies of ``log``, ``--jobs 1`` vs ``--jobs 2`` in interleaved pairs; prints the row,
    returns j2's wall and the copies."""
    folder.mkdir()
    logs = []
    for i in range(8):
        p = folder / f"log{i}.log"
        shutil.copyfile(log, p)
        logs.append(str(p))
    j1_args = [*logs, "-o", str(folder / "j1"), "--jobs", "1"]
    j2_args = [*logs, "-o", str(folder / "j2"), "--jobs", "2"]
    _once(j1_args, False)
    _once(j2_args, False)
    pairs = [(_once(j1_args, False), _once(j2_args, False)) for _ in range(runs)]
    j1 = statistics.median(p[0][0] for p in pairs)
    j2 = statistics.median(p[1][0] for p in pairs)
    ratio = statistics.median(p[1][0] / p[0][0] for p in pairs)
    c1 = statistics.median(p[0][1] for p in pairs)
    c2 = statistics.median(p[1][1] for p in pairs)
    print(f"| {label}, `--jobs 1` vs `--jobs 2` ({runs} interleaved pairs) | {j1:.2f} s vs {j2:.2f} s wall: ratio "
          f"**{ratio:.2f}** (bound 0.60); CPU {c1:.2f} vs {c2:.2f} s | - |")
    return j2, logs


def _fleet(tmp: Path, log: Path, runs: int, no_dask: bool) -> None:
    j2, logs = _scaling(tmp / "fleet", log, runs, "8 logs of 30 s")
    if no_dask:
        return
    try:
        overhead = _cluster_overhead()
    except ImportError:
        print("| LocalCluster | skipped: the fleet extra (dask[distributed]) is not installed | - |")
        return
    d, _ = _once([*logs, "-o", str(tmp / "dask"), "--dask", "local", "--jobs", "2"], False)
    print(f"| 8 logs on a LocalCluster of 2 workers (`--dask local -j 2`, 1 run) | {d:.2f} s vs {j2:.2f} s for "
          f"`--jobs 2`; cluster start + first task + shut-down alone {overhead:.2f} s | - |")


if __name__ == "__main__":
    main()
