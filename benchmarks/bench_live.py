"""CPU use of ``tiltcan run`` at nominal load, as a fraction of one core.

Nominal load: the three vehicle sensors (pendulum encoder, gyro, accelerometer)
at 1 kHz each, 3000 frames/s, replayed in real time over python-can's virtual bus
into the live daemon (in a thread of this process); every output at its DBC cycle
time. The daemon thread's CPU time is read from its own CPU clock, so the
player's work is not counted. Also reports the output periods (median, p99 of
the deviation from the cycle time) and the late ticks.

    .venv/bin/python benchmarks/bench_live.py [--seconds 10]
"""

from __future__ import annotations

import argparse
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
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--pre-drain-ms", type=float, default=None,
                    help="daemon.pre_drain_ms (default: the setting's default)")
    args = ap.parse_args()

    codec = Codec()
    pot = codec.message("PotAngle").frame_id
    frames = [m for m in iter_frames(simulate("bench", seconds=args.seconds + 1.0, seed=3)) if m.arbitration_id != pot]
    channel = f"bench-live-{os.getpid()}"
    overrides = {"bus.interface": "virtual", "bus.channel": channel, "daemon.log_level": "warning"}
    if args.pre_drain_ms is not None:
        overrides["daemon.pre_drain_ms"] = args.pre_drain_ms
    settings = load_settings(overrides=overrides)
    daemon = Daemon(settings)
    result: dict[str, int] = {}
    thread = threading.Thread(target=lambda: result.setdefault("code", daemon.run()), name="tiltcan-run")
    thread.start()
    daemon.ready.wait(10.0)
    clock_id = time.pthread_getcpuclockid(thread.ident)

    outputs: list[tuple[int, float]] = []
    rec = can.Bus(interface="virtual", channel=channel,
                  can_filters=[{"can_id": 0x200, "can_mask": 0x700, "extended": False}])
    stop = threading.Event()

    def record() -> None:
        while not stop.is_set():
            msg = rec.recv(0.05)
            if msg is not None:
                outputs.append((msg.arbitration_id, msg.timestamp))

    recorder = threading.Thread(target=record, name="recorder")
    recorder.start()
    player = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)

    cpu0, wall0 = time.clock_gettime(clock_id), time.monotonic()
    replay = play(player, frames[: int(3000 * args.seconds)], stamp=True, batch_s=0.002)
    cpu1, wall1 = time.clock_gettime(clock_id), time.monotonic()
    daemon.request_stop()
    thread.join(5.0)
    stop.set()
    recorder.join(2.0)
    player.shutdown()
    rec.shutdown()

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
    return 0 if result.get("code") == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
