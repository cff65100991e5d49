"""Issue 11 on real SocketCAN: the daemon at 1,500 input frames/s, under a flood, and its
system calls per frame.

One daemon start (imports in the UML guest take tens of seconds), then in turn:
three replays of three sensors at 500 Hz each (8 s) beside the guest's own timing floor
(`cangen -g 10` at SCHED_FIFO 20, tests/vcan/floor.py); one replay under `strace -c`;
two replays with a 3 s flood (`cangen -g 0`, as fast as the guest's one CPU goes) on the
PotAngle input ID; three rounds of a replay with the daemon running, stopped, and stopped
beside a second candump, for CPU. Every phase is marked on candump's clock in events.txt.
"""

from __future__ import annotations

import math
import re
import subprocess

import numpy as np
import pytest

from . import frames as fr
from .floor import FLOOR_ID
from .hostcpu import sampler_for
from .load_verdicts import (DIAG_C, EST, OVERLOADED_DIAG_FRAMES, SENSORS, TICK_WINDOW_S, TILTCAN, LoadRun,
                            counter_gap_times, flood_verdict, on_time, sensors_fresh)
from .scripts import COMMON

pytestmark = [pytest.mark.vcan, pytest.mark.timeout(1200)]

FLOOD_ID = "103"  # PotAngle: an input ID (the kernel filter passes it), no estimator needs it
RUNS = 3
FLOODS = 2
# The whole run again (a new daemon) when the host stalled the guest through most of every
# replay or every flood (the floor then lets few of the periods be judged: measured
# at 2-24 % with another test run busy on this VM, whose hypervisor then takes the guest's
# CPU), or when no flood overloaded the loop (in CI on 2026-12-16 the stalled guest's flood
# reached the loop in bursts it kept up with: 9 TiltDiagC frames of 30 said it shed). The
# tests judge every run of every attempt: the best-of rules get more runs to choose from.
ATTEMPTS = 3
# ... "most": a replay or flood judged on less than this share of its periods (a quarter of
# a replay's ~800 ticks is far more than the 20-30 the tests need; under
# benchmarks/stall_host.py 0.33-0.48 per replay, 0.55-0.71 per flood; CI's worst: 0.02)
JUDGEABLE = 0.25
# CPU: rounds of (daemon running, stopped, stopped with a second candump), each a replay
CPU_RUNS = 3
SECONDS = 8.0

SCRIPT = r"""
D={data}
# as the unit starts it (CPUSchedulingPolicy=fifo, CPUSchedulingPriority=10): at nice 0 the
# flood's ticks woke 17-25 ms late (docs/benchmarks.md)
DAEMON_PRIO="chrt -f 10"
# outputs, the three sensor IDs and the floor's ID: the flood on 0x103 never loads the recorder
rec() {{ $REC_PRIO candump $REC_BUF -L "$CAN,200:780,100:7FE,102:7FF,{floor:X}:7FF" >> "$RECDIR/rec.log" 2>> "$JOB/candump.err" & REC=$!; wait_socket $REC; }}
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

# CPU from outside the guest (tests/vcan/hostcpu.py), in rounds of the same replay: the
# daemon running beside one candump; the daemon stopped (SIGSTOP) beside one candump; stopped
# beside two. The guest cannot measure it: UML charges whole 10 ms jiffies to whoever runs at
# the tick, and a loop woken by timers is charged by its phase against the tick, fixed for a
# whole boot (the same replay: 0-4 jiffies in two boots, 319-455 in two others; candump 68-165).
for run in $(seq {cpu_runs}); do
  for phase in running 1 2; do
    if [ $phase = running ]; then kill -CONT $DAEMON; frames_of 200 50 5; sleep 1; else kill -STOP $DAEMON; fi
    n=$phase; [ $phase = running ] && n=1
    CDS=""
    for i in $(seq $n); do candump "$CAN,100:7FC" > /dev/null & CDS="$CDS $!"; wait_socket $!; done
    chrt -f 20 cangen "$CAN" -I {floor:X} -L 8 -g 10 -n {floor_n} & FL=$!   # tests/vcan/floor.py
    mark cpu_play${{phase}}_$run
    canplayer -I "$D/replay.log" "$CAN=vcan0"
    mark cpu_played${{phase}}_$run
    wait $FL || true
    kill $CDS; wait $CDS 2>/dev/null || true
  done
done
kill -CONT $DAEMON
frames_of 200 20 5
rec_stop
sigterm_daemon
"""



@pytest.fixture(scope="module")
def load_runs(can_env, shared) -> list[LoadRun]:
    """One or more whole runs of SCRIPT (see ATTEMPTS), each with its own daemon."""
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
    script = SCRIPT.format(data=shared, floor=FLOOR_ID, runs=RUNS, flood=FLOOD_ID, floods=FLOODS, cpu_runs=CPU_RUNS,
                           floor_n=int(SECONDS * 100) - 20)
    runs: list[LoadRun] = []
    for attempt in range(1, ATTEMPTS + 1):
        with sampler_for(can_env) as cpu:
            job = can_env.run(COMMON + script, timeout=900, name=f"load{attempt}")
        job.check()
        run = LoadRun.read(job, cpu)
        runs.append(run)
        replays = [run.judged_share(run.ev[f"play{r}"] + 0.2, run.ev[f"played{r}"], _replay_floor(run, r))
                   for r in range(1, RUNS + 1)]
        floods = [(run.judged_share(run.ev[f"flood{k}"], run.ev[f"flood_end{k}"],
                                    run.floor(f"sensors{k}", f"sensors_end{k}")), run.shedding_frames(k))
                  for k in range(1, FLOODS + 1)]
        print(f"load run {attempt}: share of TiltEstimate periods where the guest kept time per replay "
              f"{replays}; per flood (share, TiltDiagC frames shedding) {floods}")
        if max(replays) >= JUDGEABLE and any(s >= JUDGEABLE and n >= OVERLOADED_DIAG_FRAMES for s, n in floods):
            break
    return runs


def _replay_floor(run: LoadRun, r: int):
    return run.floor(f"play{r}", f"played{r}")


def _replays(runs: list[LoadRun]):
    """(label, run, replay number) of every replay of every attempt."""
    return [(f"attempt {a} replay {r}", run, r) for a, run in enumerate(runs, 1) for r in range(1, RUNS + 1)]


BEST_OF = ("The host only ever adds lateness, loss and error (it cannot make the daemon "
           "faster or more accurate), so the best of the runs bounds the daemon's own behaviour; "
           "a daemon that fails on its own fails in every run.")


def test_estimate_on_time_at_1500_frames_per_second(load_runs):
    """TiltEstimate's median period within 1 % of 10 ms and its p99 at most 15 ms, judged
    where the guest kept time: the floor (tests/vcan/floor.py) at SCHED_FIFO 20 beside each
    replay shows where the host stalled the whole guest, and the periods overlapping a stall
    (or the 30 ms after it) are left out. In the best replay (BEST_OF), on at least half its
    periods, else against the floor (load_verdicts.on_time): the old loop at 1,500 frames/s
    fell behind and left half its ticks out."""
    report, good = [], []
    for label, run, r in _replays(load_runs):
        ts = run.times(EST, run.ev[f"play{r}"] + 0.2, run.ev[f"played{r}"])
        floor = _replay_floor(run, r)
        keep = floor.periods_mask(ts, after=0.03)
        gaps = np.diff(ts)
        report.append(f"{label}: TiltEstimate median {np.median(gaps) * 1e3:.3f} ms, p99 "
                      f"{np.percentile(gaps, 99) * 1e3:.2f} ms over {len(gaps)} periods, judged {keep.sum()}; "
                      f"{floor.describe()}")
        if on_time(gaps, keep, floor):
            good.append(label)
    print("\n".join(report))
    assert good, report


def test_no_sna_tilt_angle_while_every_sensor_streams(load_runs):
    """Every TiltEstimate sent while each sensor had a frame on the bus within its deadline
    (3 periods: 6 ms) carries a value, OK or DEGRADED: in the best replay (BEST_OF) all but
    0.5 % (measured with a busy host: 2-4 of 490-650 per run, judged without the 2 ms
    tick allowance of sensors_fresh), and all but 5 % in every replay with 30 judged. (When
    the host stalls the guest, canplayer stalls too and the sensors are honestly missing:
    INVALID, SNA; those ticks are left out, and so are ticks whose window
    (load_verdicts.TICK_WINDOW_S) overlaps a stall.)"""
    report = []
    for label, run, r in _replays(load_runs):
        floor = _replay_floor(run, r)
        sensors = run.sensors
        est = run.decoded(EST, run.ev[f"play{r}"] + 0.5, run.ev[f"played{r}"] - 0.05)
        streaming = [(t, v) for t, v in est if sensors_fresh(t, sensors) and not floor.excused(t - TICK_WINDOW_S, t)]
        # SNA is raw -2^23, i.e. -8388.608 deg; DEGRADED still carries a value, INVALID/INIT none
        bad = [(t, v) for t, v in streaming if not math.isfinite(v["TiltAngle"]) or abs(v["TiltAngle"]) > 180
               or v["TiltStatus"] not in (0, 1)]
        report.append((label, len(bad), len(streaming), len(est), floor.describe()))
    print("no SNA (replay, bad, judged, estimates, floor):", report)
    # ~750 ticks a replay; judged: 500-750 on a quiet host, 12-34 with the VM's other CPU busy
    judged = [(b, n) for _, b, n, _, _ in report if n >= 30]
    assert judged, report
    assert all(b <= 0.05 * n for b, n in judged), report
    assert any(b <= 0.005 * n for b, n in judged), report


def test_live_tilt_matches_tiltcan_process(load_runs):
    """Live TiltAngle within 0.05 deg RMS of `tiltcan process` on the same log: the log of the
    sensor frames as they were on the bus (candump's recording, kernel timestamps), i.e.
    what the daemon received. (The replayed file's own timestamps are not that log when the
    host starves the guest: canplayer then sends late and bunched, by a varying 10-100 ms.)
    Compared where the daemon shed nothing (DiagFramesShed unchanged from 0.3 s before to
    0.1 s after the output: with the host busy it shed after most stalls, 1 s left none), the
    recorder missed no sensor frame in the second before (it runs at SCHED_FIFO 5 with an
    8 MB buffer, tests/vcan/scripts.py) and the tick's window overlaps no stall
    (load_verdicts.TICK_WINDOW_S); in the best replay (BEST_OF), over at least 20 outputs."""
    results = []
    for a, run in enumerate(load_runs, 1):
        ref_t, ref_v = run.processed
        for r in range(1, RUNS + 1):
            t0, t1 = run.ev[f"play{r}"], run.ev[f"played{r}"]
            inputs = [f for f in run.rec if f.can_id in SENSORS and t0 <= f.t <= t1]
            diag = run.decoded(DIAG_C, t0 - 1.5, t1 + 0.3)
            diag_t = np.array([t for t, _ in diag])
            diag_shed = np.array([v["DiagFramesShed"] for _, v in diag])
            gaps = np.array(counter_gap_times(inputs))
            floor = _replay_floor(run, r)

            def clean(t: float) -> bool:
                i0, i1 = np.searchsorted(diag_t, t - 0.3), np.searchsorted(diag_t, t + 0.1)
                no_shed = 0 < i0 and i1 < len(diag_t) and diag_shed[i1] == diag_shed[i0 - 1]
                return (no_shed and not np.any((gaps > t - 1.0) & (gaps <= t))
                        and not floor.excused(t - TICK_WINDOW_S, t))

            live = [(t, v["TiltAngle"]) for t, v in run.decoded(EST, t0 + 0.5, t1)
                    if v["TiltStatus"] == 0 and clean(t)]
            err = [v - float(np.interp(t, ref_t, ref_v)) for t, v in live if ref_t[0] <= t <= ref_t[-1]]
            rms = math.sqrt(sum(e * e for e in err) / len(err)) if err else math.inf
            results.append((f"attempt {a} replay {r}", round(rms, 4), len(err), len(gaps)))
    print("live vs process (bus log): (replay, RMS deg, outputs compared, recorder's counter gaps)", results)
    assert any(rms <= 0.05 and n >= 20 for _, rms, n, _ in results), results


def test_daemon_cpu_at_most_twice_candumps(load_runs):
    """The daemon's CPU over a replay at 1,500 frames/s at most twice candump's (issue 11),
    each measured from outside the guest (tests/vcan/hostcpu.py: the host sees each guest
    process and UML's kernel in nanoseconds) as a difference between rounds of the same
    replay: daemon = (running, one candump) - (stopped, one candump); candump = (stopped, two
    candumps) - (stopped, one). The host's contention only adds CPU, so each phase's least
    over the rounds of every run counts."""
    phase: dict[str, list[float]] = {"running": [], "1": [], "2": []}
    for run in load_runs:
        for p, values in phase.items():
            values += [run.cpu.between(run.ev[f"cpu_play{p}_{r}"], run.ev[f"cpu_played{p}_{r}"])
                       for r in range(1, CPU_RUNS + 1)]
    daemon = min(phase["running"]) - min(phase["1"])
    candump = min(phase["2"]) - min(phase["1"])
    print(f"guest CPU (host s) over {SECONDS:.0f} s replays: " + "; ".join(
        f"{k} {', '.join(f'{x:.2f}' for x in v)}" for k, v in phase.items())
        + f" -> daemon {daemon:.2f} s, candump {candump:.2f} s")
    # candump is charged something: a difference of 0 is no measurement
    assert candump > 0.05 and daemon <= 2 * candump, (daemon, candump, phase)


def _strace_calls(text: str) -> int:
    m = re.search(r"^-+.*\n\s*100\.00\s+\S+\s+\S+\s+(\d+)", text, re.M)
    if m is None:  # older strace prints the total without the usecs column layout
        m = re.search(r"(\d+)\s+(?:\d+\s+)?total\s*$", text, re.M)
    assert m, text
    return int(m.group(1))


def test_at_most_1_2_system_calls_per_input_frame(load_runs):
    """System calls per input frame over a replay under `strace -c`, in every attempt."""
    for run in load_runs:
        text = run.job.text("strace.txt")
        calls = _strace_calls(text)
        frames = int(run.job.text("strace_frames.txt").split()[0])
        # canplayer itself falls behind when the host starves the guest: the ratio is what counts
        # (the per-wake-up calls are then spread over fewer frames, so it only gets harder)
        assert frames >= 0.5 * 1500 * SECONDS, frames
        per_frame = calls / frames
        print(f"strace -c: {calls} system calls for {frames} input frames = {per_frame:.3f} per frame\n{text}")
        assert per_frame <= 1.2, text


def test_overload_keeps_the_cycle_degrades_and_recovers(load_runs):
    """A 3 s flood on an input ID, twice per attempt. In every flood: TiltStatus never OK
    while the loop sheds, the daemon lives on, and where the flood overloaded the loop
    (DiagShedding in at least 10 TiltDiagC frames of it) the shed frames are counted; at
    least one flood overloads it (a guest the host stalls may deliver a flood in bursts the
    loop keeps up with: that flood is not judged further). In the best overloading flood
    (BEST_OF), judged where the guest kept time (tests/vcan/floor.py): TiltEstimate keeps
    its period (p99 at most 15 ms), TiltStatus DEGRADED whenever the sensors were on the bus
    (INVALID is the honest answer when the one-CPU guest delayed the sensors' own frames past
    their deadline), OK within 1 s after the flood with the estimate back on the 5 deg tilt."""
    verdicts = [flood_verdict(run, k) for run in load_runs for k in range(1, FLOODS + 1)]
    print("\n".join(v.report for v in verdicts))
    for v in verdicts:
        assert not v.always, (v.always, v.report)
    overloaded = [v for v in verdicts if v.overloaded]
    assert overloaded, [v.report for v in verdicts]
    assert any(not v.best for v in overloaded), [(v.best, v.report) for v in overloaded]
