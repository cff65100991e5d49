"""Where the daemon's late ticks in the UML guest come from: the guest's host scheduling.

One UML guest (tests/vcan/canenv.py). Per run: ``tiltcan run`` at SCHED_FIFO 10 in the
guest (as the unit), supervision off, two replays of the 25 s ride of
tests/vcan/test_supervision_live.py (~410 frames/s), a ``cangen -g 10`` floor at
SCHED_FIFO 20 beside each, candump recording. Runs alternate between two modes of the
guest's own host processes (the UML kernel and one host process per guest process):

* ``cfs``: as the tests run them (SCHED_OTHER, sharing the host's two CPUs);
* ``fifo``: host SCHED_FIFO 1, so no host process of normal priority delays them (the
  VM's own CPU steal still can).

Per replay (its first 2 s skipped): DiagLoopOverrun, TiltEstimate periods over 15 ms,
the floor's periods over 15 ms; per run, the host run-queue wait of the guest's two
busiest host processes (/proc/PID/task/TID/schedstat). Needs root on the host (for
sched_setscheduler) and the guest tier's tools; not part of ``make bench``.

    .venv/bin/python benchmarks/guest_host_sched.py [--rounds 2] [--replays 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from tests.vcan import frames as fr  # noqa: E402
from tests.vcan.canenv import UmlGuest  # noqa: E402
from tests.vcan.scripts import COMMON  # noqa: E402

TILTCAN = Path(sys.executable).parent / "tiltcan"
EST, DIAG_A, FLOOR = 0x200, 0x220, 0x7B0
LATE_S = 0.005  # daemon.overrun_ms, and the tests' "late period": longer than 10 + 5 ms
SKIP_S = 2.0


def guest_tids(guest: UmlGuest) -> list[int]:
    """Every host thread of this guest (its folder is on their command line)."""
    key = str(guest.dir).encode()
    tids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if key in Path(f"/proc/{pid}/cmdline").read_bytes():
                tids += [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        except OSError:
            continue
    return tids


def set_host_policy(guest: UmlGuest, fifo: bool) -> None:
    """New guest processes are cloned from existing host processes and inherit this."""
    policy, prio = (os.SCHED_FIFO, 1) if fifo else (os.SCHED_OTHER, 0)
    for tid in guest_tids(guest):
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(prio))
        except OSError:
            pass  # exited meanwhile


def schedstat(guest: UmlGuest) -> dict[int, tuple[int, int, int]]:
    out = {}
    for tid in guest_tids(guest):
        try:
            run, wait, slices = Path(f"/proc/{tid}/schedstat").read_text().split()
        except (OSError, ValueError):
            continue
        out[tid] = (int(run), int(wait), int(slices))
    return out


def script(log: Path, replays: int) -> str:
    phases = "".join(f"""
        chrt -f 20 cangen "$CAN" -g 10 -I 7B0 -L 8 -D i -n 2300 & FL=$!
        mark play{i}
        canplayer -I "$RECDIR/ride.log" "$CAN=vcan0"
        mark played{i}
        wait $FL || true
    """ for i in range(1, replays + 1))
    return COMMON + f"""
        DAEMON_PRIO="chrt -f 10"
        printf '[supervision]\\nenabled = false\\n' > "$RECDIR/config.toml"
        cp {log} "$RECDIR/ride.log"
        start_daemon --config "$RECDIR/config.toml"
        rec
        {phases}
        rec_stop
        sigterm_daemon
    """


def late_periods(ts: np.ndarray) -> int:
    return int(np.count_nonzero(np.diff(ts) > 0.010 + LATE_S))


def replay_figures(job, replays: int) -> list[tuple[int, int, int]]:
    ev = {n: float(t) for n, t in (line.split() for line in (job.dir / "events.txt").read_text().splitlines())}
    db = fr.database()
    diag = db.get_message_by_frame_id(DIAG_A)
    rec = fr.read_log(job.dir / "rec.log")
    out = []
    for i in range(1, replays + 1):
        t0, t1 = ev[f"play{i}"] + SKIP_S, ev[f"played{i}"]
        est = np.array([f.t for f in rec if f.can_id == EST and t0 <= f.t <= t1])
        floor = np.array([f.t for f in rec if f.can_id == FLOOR and t0 <= f.t <= t1])
        ov = [diag.decode(f.data, decode_choices=False)["DiagLoopOverrun"]
              for f in rec if f.can_id == DIAG_A and t0 <= f.t <= t1]
        out.append((int(ov[-1] - ov[0]), late_periods(est), late_periods(floor)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2, help="pairs of runs (fifo, cfs), interleaved")
    ap.add_argument("--replays", type=int, default=2, help="25 s replays per run")
    args = ap.parse_args(argv)
    guest = UmlGuest()
    data = guest.dir / "data"
    data.mkdir()
    sim, log = data / "ride.log", data / "ride-thin.log"
    subprocess.run([str(TILTCAN), "simulate", "--scenario", "rider-lean", "--seconds", "25", "--seed", "3",
                    "--quiet", "-o", str(sim)], check=True)
    fr.thin_log(sim, log, {0x100: 4, 0x101: 8, 0x102: 16})
    guest.start()
    print("mode  replay  DiagLoopOverrun  TiltEstimate>15ms  floor>15ms | host run-queue wait (s) of "
          "the guest's two busiest host processes, run (s)")
    totals: dict[str, list[int]] = {"fifo": [0, 0], "cfs": [0, 0]}
    try:
        for _ in range(args.rounds):
            for mode in ("fifo", "cfs"):
                set_host_policy(guest, mode == "fifo")
                before, t = schedstat(guest), time.monotonic()
                stop = threading.Event()
                last: dict[int, tuple[int, int, int]] = {}

                def sample() -> None:  # guest processes come and go: keep each one's last figures
                    while not stop.wait(0.5):
                        last.update(schedstat(guest))

                sampler = threading.Thread(target=sample, daemon=True)
                sampler.start()
                job = guest.run(script(log, args.replays), timeout=600, name=mode).check()
                stop.set()
                sampler.join()
                rows = sorted(((v[0] - before.get(k, (0, 0, 0))[0], v[1] - before.get(k, (0, 0, 0))[1])
                               for k, v in last.items()), reverse=True)[:2]
                host = ", ".join(f"{w / 1e9:.2f} (run {r / 1e9:.1f})" for r, w in rows)
                for i, (ov, late, floor) in enumerate(replay_figures(job, args.replays), 1):
                    print(f"{mode:5s} {i:6d} {ov:16d} {late:18d} {floor:11d} | {host if i == 1 else ''}", flush=True)
                    totals[mode][0] += ov
                    totals[mode][1] += floor
                print(f"      ({time.monotonic() - t:.0f} s)", flush=True)
    finally:
        set_host_policy(guest, False)
        guest.close()
    for mode, (ov, floor) in totals.items():
        print(f"{mode}: DiagLoopOverrun {ov} in all, floor late periods {floor} in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
