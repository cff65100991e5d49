"""``tiltcan process`` on long logs: wall time, real-time factor and peak RSS by log length.

    python benchmarks/bench_long_logs.py [--hours 1 4] [--formats .log .blf] [--jobs2] [--keep DIR]

The input is what a fleet records: three sensors plus the potentiometer, ~2,600 frames/s,
``tiltcan simulate --scenario rider-lean --vibration ride --seconds 300 --seed 7``; the
longer logs repeat it with timestamps shifted by 300 s per copy (candump text written in
bulk, BLF built from the same frames as python-can's writer would). Each run is the
installed ``tiltcan process LOG -o OUT -q`` under ``/usr/bin/time`` (a fresh process, start-up
included, default settings: logs over ~1,000,000 frames go through the chunked engine).
``--jobs2`` also runs two copies of the longest log with ``--jobs 2`` and reports the peak
RSS of the whole process tree (the parent and its two workers; ``/usr/bin/time`` reports
the largest single process, so the tree's sum is sampled from /proc every 50 ms).
Prints markdown rows for docs/benchmarks.md with the machine and the load average.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
BASE_SECONDS = 300.0


def _tiltcan() -> str:
    exe = Path(sys.executable).with_name("tiltcan")
    return str(exe) if exe.exists() else "tiltcan"


def build(folder: Path, hours: list[float], formats: list[str]) -> dict[tuple[str, str], Path]:
    """The 5 min log and its repetitions: {(label, suffix): path}."""
    import numpy as np

    from tiltcan.offline.blf import blf_bytes
    from tiltcan.offline.candump_text import candump_text
    from tiltcan.offline.readers import read_arrays

    base = folder / "base.log"
    if not base.exists():
        subprocess.run([_tiltcan(), "simulate", "--scenario", "rider-lean", "--vibration", "ride", "--seconds",
                        str(BASE_SECONDS), "--seed", "7", "--no-truth", "--quiet", "-o", str(base)], check=True)
    fa = read_arrays(base)
    out = {}
    lengths = [("5 min", 1)] + [(f"{h:g} h", int(round(h * 3600 / BASE_SECONDS))) for h in hours]
    for label, copies in lengths:
        for suffix in formats:
            path = folder / f"{label.replace(' ', '')}{suffix}"
            out[(label, suffix)] = path
            if path.exists():
                continue
            if suffix == ".log":
                with path.open("wb") as f:
                    for k in range(copies):
                        f.write(candump_text(fa.t + k * BASE_SECONDS, fa.fid, fa.data, "vcan0"))
            else:
                t = np.concatenate([fa.t + k * BASE_SECONDS for k in range(copies)])
                path.write_bytes(blf_bytes(t, np.tile(fa.fid, copies), np.tile(fa.data, (copies, 1)), 0))
    return out


def _tree_rss_kb(pid: int) -> int:
    """Resident set of ``pid`` and all its descendants (kB), from /proc."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            todo += [int(c) for c in Path(f"/proc/{p}/task/{p}/children").read_text().split()]
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except OSError:
            pass
    return total


def timed(cmd: list[str]) -> tuple[float, float, int]:
    """(wall s, peak RSS MB of the largest process, peak RSS MB of the process tree below
    /usr/bin/time)."""
    with tempfile.NamedTemporaryFile("r") as stats:
        proc = subprocess.Popen(["/usr/bin/time", "-f", "%e %M", "-o", stats.name, *cmd])
        peak = 0
        stop = threading.Event()

        def sample() -> None:
            nonlocal peak
            while not stop.is_set():
                peak = max(peak, _tree_rss_kb(proc.pid))
                time.sleep(0.05)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        rc = proc.wait()
        stop.set()
        sampler.join()
        if rc:
            raise SystemExit(f"{' '.join(cmd)}: exit {rc}")
        wall, rss = stats.read().split()[-2:]
    return float(wall), int(rss) / 1024, peak // 1024


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, nargs="+", default=[1.0, 4.0])
    ap.add_argument("--formats", nargs="+", default=[".log", ".blf"])
    ap.add_argument("--jobs2", action="store_true", help="also two copies of the longest log with --jobs 2")
    ap.add_argument("--keep", type=Path, help="build the logs here and keep them (default: a temporary folder)")
    args = ap.parse_args(argv)
    folder = args.keep or Path(tempfile.mkdtemp(prefix="tiltcan-long-"))
    folder.mkdir(parents=True, exist_ok=True)
    try:
        logs = build(folder, args.hours, args.formats)
        print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
              f"python {platform.python_version()}; load before {os.getloadavg()[0]:.2f}")
        print("| log | format | size | wall | real-time factor | peak RSS |")
        print("|---|---|---|---|---|---|")
        for (label, suffix), path in logs.items():
            span = BASE_SECONDS * (1 if label == "5 min" else float(label.split()[0]) * 3600 / BASE_SECONDS)
            wall, rss, _ = timed([_tiltcan(), "process", str(path), "-o", str(folder / f"out{suffix}"), "-q"])
            print(f"| {label} | {suffix} | {path.stat().st_size / 1e6:.0f} MB | {wall:.1f} s | {span / wall:.0f}x "
                  f"| {rss:.0f} MB |", flush=True)
        if args.jobs2:
            label, suffix = f"{max(args.hours):g} h", args.formats[0]
            src = logs[(label, suffix)]
            pair = folder / "pair"
            pair.mkdir(exist_ok=True)
            copies = []
            for k in (1, 2):
                dst = pair / f"{k}{suffix}"
                if not dst.exists():
                    os.link(src, dst)
                copies.append(str(dst))
            outdir = folder / "pair-out"
            outdir.mkdir(exist_ok=True)
            wall, rss, tree = timed([_tiltcan(), "process", *copies, "-o", str(outdir), "-q", "--jobs", "2"])
            print(f"| 2 x {label}, --jobs 2 | {suffix} | - | {wall:.1f} s | - | {rss:.0f} MB largest process, "
                  f"{tree} MB the whole tree |")
        print(f"load after {os.getloadavg()[0]:.2f}")
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
