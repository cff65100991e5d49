"""CPU use of ``tiltcan run`` at nominal load, as a fraction of one core.

Nominal load: the three vehicle sensors (pendulum encoder, gyro, accelerometer)
at 1 kHz each, 3000 frames/s, replayed in real time over python-can's virtual bus
into the live daemon (in a thread of this process); every output at its DBC cycle
time. The daemon thread's CPU time is read from its own CPU clock, so the
player's work is not counted. Also reports the output periods (median, p99 of
the deviation from the cycle time) and the late ticks.

This VM's run-to-run spread is about +-10 %, so the figure is the median of
``--runs`` runs, each with a fresh daemon.

``--supervision`` runs live supervision (eq. 29) during the run, every 2 s over a 4 s
window, its fits in slices after the ticks (benchmarks/bench_supervision.py compares
runs with and without it).

    .venv/bin/python benchmarks/bench_live.py [--seconds 10] [--runs 3] [--supervision]
"""

from __future__ import annotations

import argparse
import math
import os
import threading
import time

import can
import numpy as np

from tiltcan.config import load_settings
from tiltcan.live.daemon import Daemon
from tiltcan.live.replay import play
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames
from tiltcan.wire import Codec

TARGET = 0.10  # of one core


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each run")
    ap.add_argument("--runs", type=int, default=3, help="runs; the figure is their median")
    ap.add_argument("--pre-drain-ms", type=float, default=None,
                    help="daemon.pre_drain_ms (default: the setting's default)")
    ap.add_argument("--supervision", action="store_true",
                    help="live supervision on (interval 2 s, window 4 s)")
    args = ap.parse_args()
    codec = Codec()
    fractions, ok = [], True
    for run in range(1, args.runs + 1):
        print(f"-- run {run} of {args.runs}")
        fraction, code = run_once(codec, args.seconds, args.pre_drain_ms, f"bench-live-{os.getpid()}-{run}",
                                  args.supervision)[:2]
        fractions.append(fraction)
        ok = ok and code == 0
    median = float(np.median(fractions))
    print(f"daemon CPU, median of {args.runs} runs: {median:.3f} of one core (runs: "
          f"{', '.join(f'{f:.3f}' for f in fractions)}; target <= {TARGET:.2f}: {'met' if median <= TARGET else 'NOT met'})")
    return 0 if ok else 1


def run_once(codec: Codec, seconds: float, pre_drain_ms: float | None, channel: str,
             supervision: bool = False) -> tuple[float, int, float, int, list[float]]:
    """One run: (the daemon thread's CPU as a fraction of one core, the daemon's exit code,
    TiltEstimate's p99 |period - 10 ms| in s, late ticks, each supervision slice's CPU in s)."""
    pot = codec.message("PotAngle").frame_id
    frames = [m for m in iter_frames(simulate("bench", seconds=seconds + 1.0, seed=3)) if m.arbitration_id != pot]
    overrides = {"bus.interface": "virtual", "bus.channel": channel, "daemon.log_level": "warning"}
    if pre_drain_ms is not None:
        overrides["daemon.pre_drain_ms"] = pre_drain_ms
    if supervision:
        overrides.update({"supervision.enabled": True, "supervision.window_s": 4.0, "supervision.interval_s": 2.0,
                          "supervision.apply_after_s": 1.0})
    settings = load_settings(overrides=overrides)
    daemon = Daemon(settings)
    slices = _time_slices(daemon) if supervision else []
    result: dict[str, int] = {}
    thread = threading.Thread(target=lambda: result.setdefault("code", daemon.run()), name="tiltcan-run")
    thread.start()
    daemon.ready.wait(10.0)
    clock_id = time.pthread_getcpuclockid(thread.ident)

    # One bus for the rig (sensor frames out, outputs logged), as on a bench where one
    # interface does both: the virtual bus deep-copies every frame sent into the queue of
    # every other bus on the channel, in the sender's thread, so each extra bus would
    # charge the daemon a copy per output frame that SocketCAN does not make.
    outputs: list[tuple[int, float]] = []
    rig = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True,
                  can_filters=[{"can_id": 0x200, "can_mask": 0x700, "extended": False}])
    stop = threading.Event()

    def record() -> None:
        while not stop.is_set():
            msg = rig.recv(0.05)
            if msg is not None:
                outputs.append((msg.arbitration_id, msg.timestamp))

    recorder = threading.Thread(target=record, name="recorder")
    recorder.start()

    cpu0, wall0 = time.clock_gettime(clock_id), time.monotonic()
    replay = play(rig, frames[: int(3000 * seconds)], stamp=True, batch_s=0.002)
    cpu1, wall1 = time.clock_gettime(clock_id), time.monotonic()
    daemon.request_stop()
    thread.join(5.0)
    stop.set()
    recorder.join(2.0)
    rig.shutdown()

    fraction = (cpu1 - cpu0) / (wall1 - wall0)
    print(f"input frames: {replay.sent} in {wall1 - wall0:.2f} s ({replay.sent / (wall1 - wall0):.0f}/s, 3 sensors at 1 kHz)")
    print(f"daemon CPU: {fraction:.3f} of one core (target <= {TARGET:.2f}) "
          f"[{(cpu1 - cpu0) / max(replay.sent, 1) * 1e6:.1f} us per input frame incl. outputs]")
    for msg in codec.db.messages:
        if msg.senders != ["TILTCAN"]:
            continue
        times = np.array([t for cid, t in outputs if cid == msg.frame_id])
        if times.size < 3:
            continue
        nominal = msg.cycle_time / 1000.0
        gaps = np.diff(times)
        print(f"{msg.name:16s} cycle {msg.cycle_time:4d} ms: median {np.median(gaps) * 1e3:8.3f} ms, "
              f"p99 |dev| {np.percentile(np.abs(gaps - nominal), 99) * 1e3:6.3f} ms ({times.size} frames)")
    c = daemon.pipeline.counters
    print(f"pre-drain {daemon.scheduler.drain_s * 1e3:g} ms; late ticks (> {settings.daemon.overrun_ms} ms): {daemon.scheduler.total_overruns}; "
          f"inputs used {c.inputs_used}, e2e errors {c.e2e_errors}, lost {c.frames_lost}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    sup = daemon.pipeline.supervisor
    if sup is not None:
        cpu = np.array(slices) * 1e3
        print(f"supervision: {sup.windows} windows, {sup.updates} updates, {sup.rejected} rejected, "
              f"{sup.late} late, {sup.failures} failed; {len(cpu)} slices, CPU median "
              f"{np.median(cpu) if len(cpu) else math.nan:.3f} ms, max {cpu.max() if len(cpu) else math.nan:.3f} ms; "
              f"DiagLoopOverrun {c.loop_overruns}")
    est = np.array([t for cid, t in outputs if cid == codec.message("TiltEstimate").frame_id])
    p99 = float(np.percentile(np.abs(np.diff(est) - 0.010), 99)) if est.size > 2 else math.nan
    return fraction, result.get("code", 1), p99, daemon.scheduler.total_overruns, slices


def _time_slices(daemon: Daemon) -> list[float]:
    """The thread CPU time of every supervision slice (the supervisor's per-tick call while an
    update is in progress)."""
    sup = daemon.pipeline.supervisor
    times: list[float] = []
    on_tick = sup.on_tick

    def timed(now: float) -> None:
        busy = sup.busy
        t0 = time.thread_time()
        on_tick(now)
        if busy:
            times.append(time.thread_time() - t0)

    sup.on_tick = timed
    return times


if __name__ == "__main__":
    raise SystemExit(main())
