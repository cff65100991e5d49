"""`tiltcan calibrate` wall time on a 10 s log of three sensors (and the pot) at 1 kHz.

    .venv/bin/python benchmarks/bench_calibrate.py [--runs N] [--method newton|scipy]

Issue 9: target 2 s, bound 10 s. The log is the calibration motion (1.5 deg chirp
0.2-5 Hz) with idle vibration on the default rig, every input at 1 kHz (the `bench`
scenario's sensors), written as a candump .log; the time is the whole command in
process (read + decode + fit of all groups + write), median of --runs runs, as CPU time
(time.process_time: what the command costs) and wall time (what a user waits, inflated
when other processes share the two cores).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

TARGET_S = 2.0
BOUND_S = 10.0


def main(argv: list[str] | None = None) -> int:
    from tiltcan.cli import main as tiltcan
    from tiltcan.sim import simulate
    from tiltcan.sim.logwriter import write_log
    from tiltcan.sim.scenarios import SCENARIOS

    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--method", default="newton", choices=("newton", "scipy"))
    ap.add_argument("--primary", action="append", choices=("kalman", "adaptive"),
                    help="estimation.primary to calibrate for (repeatable; default both: adaptive adds "
                         "the pendulum-nonlinear stage)")
    args = ap.parse_args(argv)
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "cal1k.log"
        result = simulate("calibration", 10.0, "idle", 1, sensors=SCENARIOS["bench"].sensors)
        summary = write_log(result, log, truth=False)
        for primary in args.primary or ("kalman", "adaptive"):
            walls, cpus = [], []
            for i in range(args.runs):
                c0, t0 = time.process_time(), time.perf_counter()
                rc = tiltcan(["calibrate", str(log), "-o", str(Path(tmp) / f"p{i}.toml"), "--method", args.method,
                              "--set", f"estimation.primary={primary}", "-q"])
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
                if rc != 0:
                    print(f"calibrate failed (exit {rc})")
                    return 1
            med, cpu = statistics.median(walls), statistics.median(cpus)
            worst = max(worst, cpu)
            # the host is shared: CPU time is the figure other processes do not inflate
            verdict = "meets target" if cpu <= TARGET_S else ("within bound" if cpu <= BOUND_S else "OVER BOUND")
            print(f"calibrate --method {args.method}, primary {primary}: 10 s log, {summary.total} frames (3 sensors "
                  f"+ pot at 1 kHz), median of {args.runs} runs: {cpu:.2f} s CPU, {med:.2f} s wall (min "
                  f"{min(walls):.2f}, max {max(walls):.2f}); target {TARGET_S:g} s, bound {BOUND_S:g} s (on CPU "
                  f"time): {verdict}")
    return 0 if worst <= BOUND_S else 1

if __name__ == "__main__":
    raise SystemExit(main())
