"""Issue 11 on real SocketCAN: the daemon at 1,500 input frames/s, under a flood, and its
system calls per frame.

One daemon start (imports in the UML guest take tens of seconds), then in turn:
three replays of three sensors at 500 Hz each (8 s) beside the guest's own timing floor
(`cangen -g 10` at SCHED_FIFO 20, tests/vcan/floor.py); one replay under `strace -c`;
two replays with a 3 s flood (`cangen -g 0`, as fast as the guest's one CPU goes) on the
PotAngle input ID; three replays with TiltEstimate every 7 ms and a candump beside, for
CPU. Every phase is marked on candump's clock in events.txt.
"""

from __future__ import annotations

import math
import re
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from . import frames as fr
from .floor import FLOOR_ID, Floor
from .scripts import COMMON

pytestmark = [pytest.mark.vcan, pytest.mark.timeout(1200)]

TILTCAN = Path(sys.executable).parent / "tiltcan"
EST, DIAG_C = 0x200, 0x222
FLOOD_ID = "103"  # PotAngle: an input ID (the kernel filter passes it), no estimator needs it
RUNS = 3
FLOODS = 2
# The whole run once more when the host stalled the guest through most of every replay or of
# every flood (the floor then lets less than half the periods be judged: measured at 2-24 %
# with another test run busy on this VM, whose hypervisor then takes the guest's CPU)
ATTEMPTS = 2
# CPU replays: the three in which the floor shows the fewest stalls count (a stall is charged
# in whole jiffies to whoever runs when the guest resumes, and the daemon's overdue tick runs
# first then: with another test run busy on this VM, 372-426 ticks against 246-259 quiet)
CPU_RUNS = 5
SECONDS = 8.0

SCRIPT = r"""
D={data}
# as the unit starts it (CPUSchedulingPolicy=fifo, CPUSchedulingPriority=10): at nice 0 the
# flood's ticks woke 17-25 ms late (docs/benchmarks.md)
DAEMON_PRIO="chrt -f 10"
# outputs, the three sensor IDs and the floor's ID: the flood on 0x103 never loads the recorder
rec() {{ candump -L "$CAN,200:780,100:7FE,102:7FF,{floor:X}:7FF" >> "$RECDIR/rec.log" 2>> "$JOB/candump.err" & REC=$!; wait_socket $REC; }}
ticks() {{ awk '{{print $14 + $15}}' /proc/$1/stat; }}
cp "$D/base.toml" "$RECDIR/tiltcan.toml"
start_daemon --config "$RECDIR/tiltcan.toml"
rec
for run in $(seq {runs}); do
  candump "$CAN,100:7FC" > /dev/null & CD=$!   # the reference for the daemon's CPU
  wait_socket $CD
  chrt -f 20 cangen "$CAN" -I {floor:X} -L 8 -g 10 -n {floor_n} & FL=$!   # tests/vcan/floor.py
  mark play$run
  canplayer -I "$D/replay.log" "$CAN=vcan0"
  mark played$run
  wait $FL || true
  kill $CD; wait $CD 2>/dev/null || true
  frames_of 200 20 5
done

# system calls per input frame at the nominal rate
candump "$CAN,100:7FC" > "$RECDIR/strace_in.log" & CD=$!
wait_socket $CD
strace -c -f -p $DAEMON -o "$JOB/strace.txt" 2> "$JOB/strace.err" & ST=$!
sleep 1  # strace attached
mark strace
canplayer -I "$D/replay.log" "$CAN=vcan0"
mark strace_end
kill -INT $ST; wait $ST || true
kill $CD; wait $CD 2>/dev/null || true
wc -l < "$RECDIR/strace_in.log" > "$JOB/strace_frames.txt"
frames_of 200 20 5

# overload, twice: sensors stream all along; from 2 s to 5 s cangen floods 0x{flood}
for k in $(seq {floods}); do
  canplayer -I "$D/static.log" "$CAN=vcan0" & CP=$!
  chrt -f 20 cangen "$CAN" -I {floor:X} -L 8 -g 10 -n 900 & FL=$!   # the floor through the flood too
  mark sensors$k
  sleep 2
  mark flood$k
  timeout 3 cangen "$CAN" -I {flood} -L 8 -D r -g 0 || true
  mark flood_end$k
  wait $CP
  mark sensors_end$k
  wait $FL || true
  alive && mark alive_after_flood$k
  frames_of 200 20 5
done

# CPU against candump's (guest /proc, median of three replays), with TiltEstimate every
# 7 ms: the guest charges CPU by whole 10 ms jiffies, so a loop on a 10 ms grid is charged by
# the phase of its ticks against the jiffy (the same replay: 0.11 to 4.6 s); on a 7 ms grid
# its ticks sweep every phase (a loop busy 2 ms of each 7 was charged 1.40-1.46 s for 1.23-
# 1.30 s of wall time, where on 10 ms 0.00 and 0.92 s). 7 ms is also more work than 10.
cp "$D/cpu.toml" "$RECDIR/tiltcan.toml"; kill -HUP $DAEMON
frames_of 200 50 5
for run in $(seq {cpu_runs}); do
  candump "$CAN,100:7FC" > /dev/null & CD=$!   # the reference for the daemon's CPU
  wait_socket $CD
  chrt -f 20 cangen "$CAN" -I {floor:X} -L 8 -g 10 -n {floor_n} & FL=$!   # tests/vcan/floor.py
  d0=$(ticks $DAEMON); c0=$(ticks $CD)
  mark cpu_play$run
  canplayer -I "$D/replay.log" "$CAN=vcan0"
  mark cpu_played$run
  d1=$(ticks $DAEMON); c1=$(ticks $CD)
  wait $FL || true
  kill $CD; wait $CD 2>/dev/null || true
  echo "$run $((d1 - d0)) $((c1 - c0))" >> "$JOB/cpu.txt"
done
frames_of 200 20 5
rec_stop
sigterm_daemon
"""


def _events(job) -> dict[str, float]:
    return {ln.split()[0]: float(ln.split()[1]) for ln in job.text("events.txt").splitlines()}


@pytest.fixture(scope="module")
def load_run(can_env, shared):
    sim = shared / "sim.log"
    subprocess.run([str(TILTCAN), "simulate", "--scenario", "sigmoid", "--seconds", str(SECONDS),
                    "--seed", "11", "--quiet", "-o", str(sim)], check=True)
    # PendulumAngle 500 Hz as simulated, GyroRate and AccelXY 1 kHz -> 500 Hz, PotAngle dropped
    thinned = shared / "thinned.log"
    fr.thin_log(sim, thinned, {0x101: 2, 0x102: 2})
    frames = [f for f in fr.read_log(thinned) if f.can_id != 0x103]
    fr.write_log(shared / "replay.log", frames)
    fps = len(frames) / (frames[-1].t - frames[0].t)
    assert 1450 <= fps <= 1550, fps
    db = fr.database()
    rates = {"PendulumAngle": 500.0, "GyroRate": 500.0, "AccelXY": 500.0}
    fr.write_log(shared / "static.log", fr.nominal_sensors(db, 10.0, tilt_deg=5.0, rates=rates))
    base = (fr.REPO / "config" / "tiltcan.toml").read_text()
    (shared / "base.toml").write_text(base)
    (shared / "cpu.toml").write_text(base.replace("estimate_cycle_ms = 0", "estimate_cycle_ms = 7"))
    assert (shared / "cpu.toml").read_text() != base
    script = SCRIPT.format(data=shared, floor=FLOOR_ID, runs=RUNS, flood=FLOOD_ID, floods=FLOODS, cpu_runs=CPU_RUNS,
                           floor_n=int(SECONDS * 100) - 20)
    for attempt in range(1, ATTEMPTS + 1):
        job = can_env.run(COMMON + script, timeout=900, name=f"load{attempt}")
        job.check()
        rec, ev = fr.read_log(job.dir / "rec.log"), _events(job)
        shares = _judged_shares(rec, ev)
        print(f"load run {attempt}: share of TiltEstimate periods where the guest kept time, "
              f"per replay and per flood: {shares}")
        if max(shares["replays"]) >= 0.5 and max(shares["floods"]) >= 0.5:
            break
    return job, rec, ev, frames


def _judged_shares(rec, ev) -> dict[str, list[float]]:
    """Per replay and per flood, the share of TiltEstimate's periods the floor lets be judged."""
    def share(a: float, b: float, f0: float, f1: float) -> float:
        ts = _times(rec, EST, a, b)
        keep = Floor.from_frames(rec, f0, f1).periods_mask(ts, after=0.03)
        return round(float(keep.mean()), 3) if keep.size else 0.0
    return {"replays": [share(ev[f"play{r}"] + 0.2, ev[f"played{r}"], ev[f"play{r}"], ev[f"played{r}"])
                        for r in range(1, RUNS + 1)],
            "floods": [share(ev[f"flood{k}"], ev[f"flood_end{k}"], ev[f"sensors{k}"], ev[f"sensors_end{k}"])
                       for k in range(1, FLOODS + 1)]}


def _times(rec, can_id, t0, t1) -> np.ndarray:
    return np.array([f.t for f in rec if f.can_id == can_id and t0 <= f.t <= t1])


def _decoded(rec, can_id, t0, t1):
    msg = fr.database().get_message_by_frame_id(can_id)
    return [(f.t, msg.decode(f.data, decode_choices=False)) for f in rec
            if f.can_id == can_id and t0 <= f.t <= t1]


def _floor(rec, ev, run) -> Floor:
    return Floor.from_frames(rec, ev[f"play{run}"], ev[f"played{run}"])


BEST_OF = ("The host only ever adds lateness, loss and error (it cannot make the daemon "
           "faster or more accurate), so the best of the runs bounds the daemon's own behaviour; "
           "a daemon that fails on its own fails in every run.")


def test_estimate_on_time_at_1500_frames_per_second(load_run):
    """TiltEstimate's median period within 1 % of 10 ms and its p99 at most 15 ms, judged
    where the guest kept time: the floor (tests/vcan/floor.py) at SCHED_FIFO 20 beside each
    replay shows where the host stalled the whole guest, and the periods overlapping a stall
    (or the 30 ms after it) are left out. In the best of the three runs (BEST_OF), on at least
    half its periods: the old loop at 1,500 frames/s fell behind and left half its ticks out."""
    job, rec, ev, _ = load_run
    report, good = [], []
    for run in range(1, RUNS + 1):
        ts = _times(rec, EST, ev[f"play{run}"] + 0.2, ev[f"played{run}"])
        floor = _floor(rec, ev, run)
        keep = floor.periods_mask(ts, after=0.03)
        gaps = np.diff(ts)
        report.append(f"run {run}: TiltEstimate median {np.median(gaps) * 1e3:.3f} ms, p99 "
                      f"{np.percentile(gaps, 99) * 1e3:.2f} ms over {len(gaps)} periods, judged {keep.sum()}; "
                      f"{floor.describe()}")
        if _on_time(gaps, keep, floor):
            good.append(run)
    print("\n".join(report))
    assert good, report


def _on_time(gaps: np.ndarray, keep: np.ndarray, floor: Floor, med_tol_s: float = 0.0001,
             p99_s: float = 0.015) -> bool:
    """Median period within ``med_tol_s`` of 10 ms and p99 at most ``p99_s`` over the judged periods
    when the floor lets at least half be judged. When the host stalled the guest through
    most of the phase (seen with another test run busy on this VM: 120-190 stalls per 8 s,
    3-4 s of them), against the floor instead: the same median bound and the p99's excess
    over the median no more than the floor's own plus 5 ms (the old loop, which fell behind
    on its own, nearly stopped: its p99 was hundreds of ms)."""
    if keep.sum() >= 0.5 * len(gaps):
        judged = gaps[keep]
        return abs(float(np.median(judged)) - 0.010) <= med_tol_s and float(np.percentile(judged, 99)) <= p99_s
    fd = np.diff(floor.t)
    excess = float(np.percentile(gaps, 99) - np.median(gaps))
    return (abs(float(np.median(gaps)) - 0.010) <= med_tol_s
            and excess <= float(np.percentile(fd, 99) - np.median(fd)) + 0.005)


def test_no_sna_tilt_angle_while_every_sensor_streams(load_run):
    """Every TiltEstimate sent while each sensor had a frame on the bus within its deadline
    (3 periods: 6 ms) carries a value, OK or DEGRADED: in the best run (BEST_OF) all but
    0.5 % (measured with a busy host: 2-4 of 490-650 per run, judged without the 2 ms
    tick allowance below), and all but 5 % in every run. (When the host stalls the guest, canplayer stalls too
    and the sensors are honestly missing: INVALID, SNA; those ticks are left out.)"""
    job, rec, ev, _ = load_run
    sensors = {cid: [f.t for f in rec if f.can_id == cid] for cid in (0x100, 0x101, 0x102)}
    report = []
    for run in range(1, RUNS + 1):
        floor = _floor(rec, ev, run)
        est = _decoded(rec, EST, ev[f"play{run}"] + 0.5, ev[f"played{run}"] - 0.05)
        streaming = [(t, v) for t, v in est if _sensors_fresh(rec, t, sensors) and not floor.excused(t - 0.1, t)]
        # SNA is raw -2^23, i.e. -8388.608 deg; DEGRADED still carries a value, INVALID/INIT none
        bad = [(t, v) for t, v in streaming if not math.isfinite(v["TiltAngle"]) or abs(v["TiltAngle"]) > 180
               or v["TiltStatus"] not in (0, 1)]
        report.append((run, len(bad), len(streaming), len(est), floor.describe()))
    print("no SNA (run, bad, judged, estimates, floor):", report)
    # ~750 ticks a run; judged: 500-750 on a quiet host, 12-34 with the VM's other CPU busy
    judged = [(b, n) for _, b, n, _, _ in report if n >= 30]
    assert judged, report
    assert all(b <= 0.05 * n for b, n in judged), report
    assert any(b <= 0.005 * n for b, n in judged), report


def _counter_gap_times(frames) -> list[float]:
    """Bus times at which a sensor's alive counter skipped (a frame the recorder missed)."""
    last: dict[int, int] = {}
    out = []
    for f in frames:
        c = f.data[1] & 0x0F
        if f.can_id in last and (c - last[f.can_id]) % 15 != 1:
            out.append(f.t)
        last[f.can_id] = c
    return out


def _processed_bus_log(rec, tmp_path) -> tuple[np.ndarray, np.ndarray]:
    """`tiltcan process` on the sensor frames as recorded on the bus: (time, TiltAngle) of
    its OK TiltEstimate outputs."""
    db = fr.database()
    log = tmp_path / "bus.log"
    fr.write_log(log, [f for f in rec if f.can_id in (0x100, 0x101, 0x102)])
    out = tmp_path / "processed.log"
    subprocess.run([str(TILTCAN), "process", str(log), "-o", str(out)], check=True, capture_output=True)
    ref = [(f.t, db.decode_message(f.can_id, f.data, decode_choices=False)) for f in fr.read_log(out)
           if f.can_id == EST]
    ref = [(t, v["TiltAngle"]) for t, v in ref if v["TiltStatus"] == 0]
    return np.array([t for t, _ in ref]), np.array([v for _, v in ref])


def test_live_tilt_matches_tiltcan_process(load_run, tmp_path):
    """Live TiltAngle within 0.05 deg RMS of `tiltcan process` on the same log: the log of the
    sensor frames as they were on the bus (candump's recording, kernel timestamps), i.e.
    what the daemon received. (The replayed file's own timestamps are not that log when the
    host starves the guest: canplayer then sends late and bunched, by a varying 10-100 ms.)
    Compared where the daemon shed nothing (DiagFramesShed unchanged from 0.3 s before to
    0.1 s after the output: with the host busy it shed after most stalls, 1 s left none), the recorder missed no sensor frame in the second before and
    the guest kept time (tests/vcan/floor.py); in the best run (BEST_OF)."""
    job, rec, ev, _ = load_run
    db = fr.database()
    rms_all, counts = [], []
    # the whole recording's sensor frames from the daemon's start: the estimators carry their
    # state (the Kalman's bias, ...) from one replay into the next, so the reference must too
    ref_t, ref_v = _processed_bus_log(rec, tmp_path)
    for run in range(1, RUNS + 1):
        t0, t1 = ev[f"play{run}"], ev[f"played{run}"]
        inputs = [f for f in rec if f.can_id in (0x100, 0x101, 0x102) and t0 <= f.t <= t1]
        diag = _decoded(rec, DIAG_C, t0 - 1.5, t1 + 0.3)
        diag_t = np.array([t for t, _ in diag])
        diag_shed = np.array([v["DiagFramesShed"] for _, v in diag])
        gaps = np.array(_counter_gap_times(inputs))
        floor = _floor(rec, ev, run)

        def clean(t: float) -> bool:
            i0, i1 = np.searchsorted(diag_t, t - 0.3), np.searchsorted(diag_t, t + 0.1)
            no_shed = 0 < i0 and i1 < len(diag_t) and diag_shed[i1] == diag_shed[i0 - 1]
            return (no_shed and not np.any((gaps > t - 1.0) & (gaps <= t))
                    and not floor.excused(t - 0.1, t))

        live = [(t, v["TiltAngle"]) for t, v in _decoded(rec, EST, t0 + 0.5, t1) if v["TiltStatus"] == 0 and clean(t)]
        err = [v - float(np.interp(t, ref_t, ref_v)) for t, v in live if ref_t[0] <= t <= ref_t[-1]]
        counts.append(len(err))
        if err:
            rms_all.append(math.sqrt(sum(e * e for e in err) / len(err)))
        else:
            rms_all.append(math.inf)
    print("live vs process (bus log) RMS per run (deg):", ", ".join(f"{r:.4f}" for r in rms_all),
          f"over {counts} outputs")
    assert any(r <= 0.05 and n >= 20 for r, n in zip(rms_all, counts)), (rms_all, counts)


def test_daemon_cpu_at_most_twice_candumps(load_run):
    """The daemon's CPU over a replay at 1,500 frames/s at most twice candump's over the same
    replay, median of three (issue 11), read from the guest's /proc with TiltEstimate every
    7 ms (see the script: on the 10 ms grid the guest's jiffy accounting charges the loop by
    its phase, not by its work); the three of CPU_RUNS replays with the fewest stalls."""
    job, rec, ev, _ = load_run
    rows = [tuple(int(x) for x in ln.split()) for ln in job.text("cpu.txt").splitlines()]
    assert len(rows) == CPU_RUNS
    stalled = [Floor.from_frames(rec, ev[f"cpu_play{r}"], ev[f"cpu_played{r}"]).stalled_s(
        ev[f"cpu_play{r}"] + 0.3, ev[f"cpu_played{r}"] - 0.3) for r, _, _ in rows]
    kept = sorted(range(len(rows)), key=lambda i: stalled[i])[:3]
    daemon = statistics.median(rows[i][1] for i in kept)
    candump = statistics.median(rows[i][2] for i in kept)
    print(f"CPU ticks (1/100 s) over {SECONDS:.0f} s replays, TiltEstimate every 7 ms: daemon "
          f"{[r[1] for r in rows]}, candump {[r[2] for r in rows]}, stalled s "
          f"{[round(x, 2) for x in stalled]}; kept replays {[i + 1 for i in sorted(kept)]}")
    assert candump > 0 and daemon <= 2 * candump, (daemon, candump)


def _strace_calls(text: str) -> int:
    m = re.search(r"^-+.*\n\s*100\.00\s+\S+\s+\S+\s+(\d+)", text, re.M)
    if m is None:  # older strace prints the total without the usecs column layout
        m = re.search(r"(\d+)\s+(?:\d+\s+)?total\s*$", text, re.M)
    assert m, text
    return int(m.group(1))


def test_at_most_1_2_system_calls_per_input_frame(load_run):
    job, *_ = load_run
    text = job.text("strace.txt")
    calls = _strace_calls(text)
    frames = int(job.text("strace_frames.txt").split()[0])
    # canplayer itself falls behind when the host starves the guest: the ratio is what counts
    # (the per-wake-up calls are then spread over fewer frames, so it only gets harder)
    assert frames >= 0.5 * 1500 * SECONDS, frames
    per_frame = calls / frames
    print(f"strace -c: {calls} system calls for {frames} input frames = {per_frame:.3f} per frame\n{text}")
    assert per_frame <= 1.2, text


def _sensors_fresh(rec, t: float, last: dict[int, list[float]], deadline: float = 0.006,
                   tick_s: float = 0.002) -> bool:
    """Every sensor had a frame on the bus within ``deadline`` (3 periods of 500 Hz) of an
    output sent at ``t``, received before its tick began: the tick reads the clock, judges
    each input's age and encodes before the send, so a frame on the bus within ``tick_s``
    before the send may have come after the judgement (then within the deadline of any tick
    start in [t - tick_s, t])."""
    import bisect

    for ts in last.values():
        i = bisect.bisect_right(ts, t - tick_s) - 1
        if i < 0 or t - ts[i] > deadline:
            return False
    return True


def test_overload_keeps_the_cycle_degrades_and_recovers(load_run, tmp_path):
    """A 3 s flood on an input ID, twice: in every flood the loop sheds (DiagShedding in most
    TiltDiagC frames of the flood), TiltStatus is never OK while it sheds, the shed frames are
    counted and the daemon lives on. In the better flood (BEST_OF), judged where the guest
    kept time (tests/vcan/floor.py): TiltEstimate keeps its period (p99 at most 15 ms),
    TiltStatus DEGRADED whenever the sensors were on the bus (INVALID is the honest answer
    when the one-CPU guest delayed the sensors' own frames past their deadline), OK within
    1 s after the flood with the estimate back on the 5 deg tilt."""
    job, rec, ev, _ = load_run
    ref = _processed_bus_log(rec, tmp_path)
    verdicts = [_flood_verdict(rec, ev, k, ref) for k in range(1, FLOODS + 1)]
    for k, (always, best) in enumerate(verdicts, 1):
        assert not always, (k, always)
    assert any(not best for _, best in verdicts), verdicts


def _flood_verdict(rec, ev, k: int, ref) -> tuple[list[str], list[str]]:
    """Flood k's failures: (those that must not happen in any flood, those judged best-of)."""
    always: list[str] = []
    best: list[str] = []
    if f"alive_after_flood{k}" not in ev:
        always.append("daemon died")
        return always, best
    t0, t1 = ev[f"flood{k}"], ev[f"flood_end{k}"]
    est_t = _times(rec, EST, t0, t1)
    floor = Floor.from_frames(rec, ev[f"sensors{k}"], ev[f"sensors_end{k}"])
    keep = floor.periods_mask(est_t, after=0.03)
    gaps = np.diff(est_t)
    if len(gaps) <= 100:
        always.append(f"{len(gaps)} TiltEstimate periods in 3 s")
        return always, best
    p99 = float(np.percentile(gaps[keep] if keep.any() else gaps, 99))
    # The daemon runs SCHED_FIFO as the unit starts it: on a quiet host p99 11.5-12.4 ms
    # (4 runs; 12.5-27 ms at nice 0, docs/benchmarks.md). The old loop stalled for seconds
    # and sent a fraction of its ticks; a loop that reads the flood before its ticks is late
    # where the floor is not.
    if not _on_time(gaps, keep, floor, med_tol_s=0.0005):
        best.append(f"median {np.median(gaps) * 1e3:.2f} ms, p99 {p99 * 1e3:.2f} ms, judged {keep.sum()} of {len(gaps)}")
    sensors = {cid: [f.t for f in rec if f.can_id == cid] for cid in (0x100, 0x101, 0x102)}
    est = _decoded(rec, EST, t0, ev[f"sensors_end{k}"])
    diag = _decoded(rec, DIAG_C, ev[f"sensors{k}"], ev[f"sensors_end{k}"])
    shedding = [t for t, v in diag if v["DiagShedding"] == 1 and t0 <= t <= t1]
    # ticks between two TiltDiagC frames (100 ms apart) that both said the loop was shedding
    diag_t = [t for t, _ in diag]
    shed_state = {t: v["DiagShedding"] for t, v in diag}

    def inside_shedding(t: float) -> bool:
        import bisect
        i = bisect.bisect_right(diag_t, t)
        return 0 < i < len(diag_t) and shed_state[diag_t[i - 1]] == 1 and shed_state[diag_t[i]] == 1

    during_all = [(t, v["TiltStatus"]) for t, v in est if t0 <= t <= t1 and inside_shedding(t)]
    during = [(t, s) for t, s in during_all if not floor.excused(t - 0.1, t)]
    fresh = [s for t, s in during if _sensors_fresh(rec, t, sensors)]
    after = [(t, v) for t, v in est if t > t1]
    ok_at = next((t for t, v in after if v["TiltStatus"] == 0), math.inf)
    shed = [v["DiagFramesShed"] for t, v in diag]
    print(f"flood {k}: TiltEstimate p99 {p99 * 1e3:.2f} ms over {keep.sum()} judged of {len(gaps)} periods "
          f"({floor.describe(t0, t1)}); statuses during {[(s, sum(1 for _, x in during if x == s)) for s in sorted({x for _, x in during})]}, "
          f"{len(fresh)} ticks with every sensor on the bus, {sum(1 for s in fresh if s == 1)} DEGRADED; "
          f"OK {ok_at - t1:.3f} s after; DiagFramesShed {shed[0]} -> {shed[-1]}; frames in/s during "
          f"{[v['DiagFramesInRate'] for t, v in diag if t0 + 1 <= t <= t1][:3]}, the loop's CPU % and p99 tick "
          f"lateness (ms) {[(v['DiagCpuLoad'], v['DiagTickLateP99']) for t, v in diag if t0 + 1 <= t <= t1][::10]}")
    if len(shedding) < 10:
        always.append(f"the flood overloaded the loop in {len(shedding)} TiltDiagC frames only")
    if not during_all or 0 in {s for _, s in during_all}:
        always.append("OK while shedding")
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
    ref_t, ref_v = ref
    end = ev[f"sensors_end{k}"]
    tail = [(t, v["TiltAngle"]) for t, v in after if v["TiltStatus"] == 0 and max(ok_at, end - 0.7) <= t <= end - 0.05]
    diff = [abs(a - float(np.interp(t, ref_t, ref_v))) for t, a in tail]
    if len(diff) < 20 or statistics.median(diff) > 0.1:
        best.append(f"after the flood: live - process |diff| {diff[:5]} over {len(diff)} OK outputs")
    return always, best
