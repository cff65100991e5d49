"""Reading one load run (tests/vcan/test_live_load.py) off candump's recording: its phases,
what the guest's floor lets be judged, and each flood's verdict.

Windows judged per output tick: the tick's own period and the two before it
(``TICK_WINDOW_S``) must overlap no stall of the whole guest (tests/vcan/floor.py). A
stall there can delay a tick's send after its work and so stamp a value computed
earlier (the sigmoid moves up to ~15 deg/s: 10 ms is 0.15 deg); a stall before that
has left nothing in the tick (its frames carry kernel stamps, and the input store
judges their age on the tick's clock).
"""

from __future__ import annotations

import bisect
import math
import statistics
import subprocess
import sys
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from tiltcan.live.load import SHED_HOLD_S

from . import frames as fr
from .canenv import JobResult
from .floor import Floor
from .hostcpu import CpuSampler

TILTCAN = Path(sys.executable).parent / "tiltcan"
EST, DIAG_C = 0x200, 0x222
SENSORS = (0x100, 0x101, 0x102)
TICK_WINDOW_S = 0.03
OVERLOADED_DIAG_FRAMES = 10  # TiltDiagC frames (every 100 ms) of a 3 s flood saying DiagShedding


@dataclass(frozen=True)
class LoadRun:
    """One whole run of the load script: its job folder, recording and phase marks."""

    job: JobResult
    rec: list
    ev: dict[str, float]
    cpu: CpuSampler | None = None  # the guest's CPU read from the host over the run

    @classmethod
    def read(cls, job: JobResult, cpu: CpuSampler | None = None) -> "LoadRun":
        ev = {ln.split()[0]: float(ln.split()[1]) for ln in job.text("events.txt").splitlines()}
        return cls(job, fr.read_log(job.dir / "rec.log"), ev, cpu)

    def times(self, can_id: int, t0: float, t1: float) -> np.ndarray:
        return np.array([f.t for f in self.rec if f.can_id == can_id and t0 <= f.t <= t1])

    def decoded(self, can_id: int, t0: float, t1: float) -> list[tuple[float, dict]]:
        msg = fr.database().get_message_by_frame_id(can_id)
        return [(f.t, msg.decode(f.data, decode_choices=False)) for f in self.rec
                if f.can_id == can_id and t0 <= f.t <= t1]

    def floor(self, start: str, end: str) -> Floor:
        return Floor.from_frames(self.rec, self.ev[start], self.ev[end])

    @cached_property
    def sensors(self) -> dict[int, list[float]]:
        """Each sensor's frame times on the bus."""
        return {cid: [f.t for f in self.rec if f.can_id == cid] for cid in SENSORS}

    @cached_property
    def processed(self) -> tuple[np.ndarray, np.ndarray]:
        """`tiltcan process` on the sensor frames as recorded on the bus, from the daemon's
        start (the estimators carry their state from phase to phase): (time, TiltAngle)
        of its OK TiltEstimate outputs. Run once per run, beside its job's files."""
        db = fr.database()
        folder = self.job.dir / "processed"
        folder.mkdir(parents=True, exist_ok=True)
        log, out = folder / "bus.log", folder / "processed.log"
        fr.write_log(log, [f for f in self.rec if f.can_id in SENSORS])
        subprocess.run([str(TILTCAN), "process", str(log), "-o", str(out)], check=True, capture_output=True)
        ref = [(f.t, db.decode_message(f.can_id, f.data, decode_choices=False)) for f in fr.read_log(out)
               if f.can_id == EST]
        ref = [(t, v["TiltAngle"]) for t, v in ref if v["TiltStatus"] == 0]
        return np.array([t for t, _ in ref]), np.array([v for _, v in ref])

    def judged_share(self, t0: float, t1: float, floor: Floor) -> float:
        """The share of TiltEstimate's periods in [t0, t1] the floor lets be judged."""
        keep = floor.periods_mask(self.times(EST, t0, t1), after=0.03)
        return round(float(keep.mean()), 3) if keep.size else 0.0

    def shedding_frames(self, k: int) -> int:
        """TiltDiagC frames saying DiagShedding during flood k."""
        t0, t1 = self.ev[f"flood{k}"], self.ev[f"flood_end{k}"]
        return sum(1 for _, v in self.decoded(DIAG_C, t0, t1) if v["DiagShedding"] == 1)


def counter_gap_times(frames) -> list[float]:
    """Bus times at which a sensor's alive counter skipped (a frame the recorder missed)."""
    last: dict[int, int] = {}
    out = []
    for f in frames:
        c = f.data[1] & 0x0F
        if f.can_id in last and (c - last[f.can_id]) % 15 != 1:
            out.append(f.t)
        last[f.can_id] = c
    return out


def sensors_fresh(t: float, last: dict[int, list[float]], deadline: float = 0.006,
                  tick_s: float = 0.002) -> bool:
    """Every sensor had a frame on the bus within ``deadline`` (3 periods of 500 Hz) of an
    output sent at ``t``, received before its tick began: the tick reads the clock, judges
    each input's age and encodes before the send, so a frame on the bus within ``tick_s``
    before the send may have come after the judgement (then within the deadline of any tick
    start in [t - tick_s, t])."""
    for ts in last.values():
        i = bisect.bisect_right(ts, t - tick_s) - 1
        if i < 0 or t - ts[i] > deadline:
            return False
    return True


def on_time(gaps: np.ndarray, keep: np.ndarray, floor: Floor, med_tol_s: float = 0.0001,
            p99_s: float = 0.015) -> bool:
    """TiltEstimate's periods ``gaps`` kept time: the median within ``med_tol_s`` of 10 ms,
    and the p99 bounded either where the guest kept time or against the guest's own jitter:

    * judged periods (``keep``, at least half of them): p99 at most ``p99_s``;
    * every period: the p99's excess over the median no more than the floor's own plus
      5 ms. This holds where the host stalled the guest through most of the phase (seen
      with another test run busy on this VM: 120-190 stalls per 8 s, 3-4 s of them), and
      where it stalled it in bursts too short for the floor to mark (a 2-5 ms stall hides
      in the floor's 5 ms slack, but lands on the daemon's busier tick: under
      benchmarks/stall_host.py a flood's judged p99 was 16.2-21.7 ms with the floor's at
      19.1-21.0 ms). On a quiet host the floor's excess is 0.3-0.6 ms: both say ~15 ms.

    The old loop, which fell behind on its own, nearly stopped: its p99 was hundreds of ms."""
    if abs(float(np.median(gaps)) - 0.010) > med_tol_s:
        return False
    if keep.sum() >= 0.5 * len(gaps) and float(np.percentile(gaps[keep], 99)) <= p99_s:
        return True
    return within_floor_jitter(gaps, floor, 0.005)


def within_floor_jitter(gaps: np.ndarray, floor: Floor, slack_s: float) -> bool:
    """The p99 of the periods ``gaps`` exceeds their median by no more than the floor's own
    p99 exceeds its median, plus ``slack_s``: a bound against the guest's jitter over the
    same phase, stalls of every length included."""
    fd = np.diff(floor.t)
    excess = float(np.percentile(gaps, 99) - np.median(gaps))
    return fd.size > 0 and excess <= float(np.percentile(fd, 99) - np.median(fd)) + slack_s


@dataclass
class FloodVerdict:
    """Flood k of one run: whether it overloaded the loop at all, the failures no flood may
    show, those judged on the better flood, and the figures printed."""

    overloaded: bool
    always: list[str]
    best: list[str]
    report: str


def flood_verdict(run: LoadRun, k: int) -> FloodVerdict:
    ev = run.ev
    if f"alive_after_flood{k}" not in ev:
        return FloodVerdict(True, ["daemon died"], [], f"flood {k}: the daemon died")
    t0, t1, end = ev[f"flood{k}"], ev[f"flood_end{k}"], ev[f"sensors_end{k}"]
    floor = run.floor(f"sensors{k}", f"sensors_end{k}")
    est_t = run.times(EST, t0, t1)
    gaps = np.diff(est_t)
    if len(gaps) <= 100:
        return FloodVerdict(True, [f"{len(gaps)} TiltEstimate periods in 3 s"], [], f"flood {k}: {len(gaps)} periods")
    always: list[str] = []
    best: list[str] = []
    keep = floor.periods_mask(est_t, after=0.03)
    p99 = float(np.percentile(gaps[keep] if keep.any() else gaps, 99))
    # The daemon runs SCHED_FIFO as the unit starts it: on a quiet host p99 11.5-12.4 ms
    # (4 runs; 12.5-27 ms at nice 0, docs/benchmarks.md). The old loop stalled for seconds
    # and sent a fraction of its ticks; a loop that reads the flood before its ticks is late
    # where the floor is not.
    if not on_time(gaps, keep, floor, med_tol_s=0.0005):
        best.append(f"median {np.median(gaps) * 1e3:.2f} ms, p99 {p99 * 1e3:.2f} ms, judged {keep.sum()} of {len(gaps)}")
    sensors = run.sensors
    est = run.decoded(EST, t0, end)
    diag = run.decoded(DIAG_C, ev[f"sensors{k}"], end)
    shedding = run.shedding_frames(k)
    diag_t = [t for t, _ in diag]
    shed_total = [v["DiagFramesShed"] for _, v in diag]
    hold = SHED_HOLD_S - TICK_WINDOW_S  # the daemon's hold, less the send-after-compute allowance

    def inside_shedding(t: float) -> bool:
        """A frame was shed within ``hold`` before the tick at t: DiagFramesShed grew between
        two TiltDiagC frames (100 ms apart) both sent in [t - hold, t]. (Two TiltDiagC frames
        that both say DiagShedding are no proof: the loop may have shed nothing for the 0.3 s
        hold in between, and then OK is the honest status; seen under stalls of the guest,
        whose flood then arrives in bursts.)"""
        i = bisect.bisect_right(diag_t, t) - 1
        while i > 0 and diag_t[i - 1] >= t - hold:
            if shed_total[i] != shed_total[i - 1]:
                return True
            i -= 1
        return False

    during_all = [(t, v["TiltStatus"]) for t, v in est if t0 <= t <= t1 and inside_shedding(t)]
    during = [(t, s) for t, s in during_all if not floor.excused(t - TICK_WINDOW_S, t)]
    fresh = [s for t, s in during if sensors_fresh(t, sensors)]
    after = [(t, v) for t, v in est if t > t1]
    ok_at = next((t for t, v in after if v["TiltStatus"] == 0), math.inf)
    shed = [v["DiagFramesShed"] for t, v in diag]
    overloaded = shedding >= OVERLOADED_DIAG_FRAMES
    if 0 in {s for _, s in during_all}:
        always.append("OK while shedding")
    if overloaded:
        if not during_all:
            always.append("no tick between two TiltDiagC frames saying the loop sheds")
        if shed[-1] <= shed[0] + 1000 and shed[-1] != 0xFFFF:
            always.append(f"shed frames not counted: {shed[0]} -> {shed[-1]}")
    if len(fresh) < 20 or sum(1 for s in fresh if s == 1) < 0.9 * len(fresh):
        best.append(f"DEGRADED in {sum(1 for s in fresh if s == 1)} of {len(fresh)} ticks with the sensors on the bus")
    if ok_at - t1 > 1.0:
        best.append(f"OK {ok_at - t1:.2f} s after the flood")
    # the estimate re-converged: in the sensor log's last 0.7 s, live TiltAngle within 0.1 deg
    # of `tiltcan process` on the sensor frames as they were on the bus, from the start (the
    # reference saw every frame the loop shed; the Kalman is still settling from the 20 deg
    # the sigmoid replays ended at, towards the static 5 deg)
    ref_t, ref_v = run.processed
    tail = [(t, v["TiltAngle"]) for t, v in after if v["TiltStatus"] == 0 and max(ok_at, end - 0.7) <= t <= end - 0.05]
    diff = [abs(a - float(np.interp(t, ref_t, ref_v))) for t, a in tail]
    if len(diff) < 20 or statistics.median(diff) > 0.1:
        best.append(f"after the flood: live - process |diff| {diff[:5]} over {len(diff)} OK outputs")
    report = (f"flood {k}: {shedding} TiltDiagC frames shedding; TiltEstimate p99 {p99 * 1e3:.2f} ms over "
              f"{keep.sum()} judged of {len(gaps)} periods ({floor.describe(t0, t1)}); statuses during "
              f"{[(s, sum(1 for _, x in during if x == s)) for s in sorted({x for _, x in during})]}, "
              f"{len(fresh)} ticks with every sensor on the bus, {sum(1 for s in fresh if s == 1)} DEGRADED; "
              f"OK {ok_at - t1:.3f} s after; DiagFramesShed {shed[0]} -> {shed[-1]}; frames in/s during "
              f"{[v['DiagFramesInRate'] for t, v in diag if t0 + 1 <= t <= t1][:3]}")
    return FloodVerdict(overloaded, always, best, report)
