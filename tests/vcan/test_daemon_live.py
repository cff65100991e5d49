"""`tiltcan run` on real SocketCAN: replay of a simulated log, cycle times, E2E, live vs
`tiltcan process`, and the bus and sensor faults of the daemon issue.

Two daemon runs (start-up in the UML guest costs tens of seconds of imports):
one replays a simulated log, the other goes through every fault in turn and
marks each phase in events.txt (same clock as candump's timestamps).
"""

from __future__ import annotations

import math
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from . import frames as fr
from .scripts import COMMON

pytestmark = pytest.mark.vcan

TILTCAN = Path(sys.executable).parent / "tiltcan"
EST, DIAG_A, DIAG_B = 0x200, 0x220, 0x221
FLOOD = 1500  # frames per flooding ID


def _events(job) -> dict[str, float]:
    out = {}
    for line in (job.dir / "events.txt").read_text().splitlines():
        name, t = line.split()
        out[name] = float(t)
    return out


def _decoded(db, frames, can_id):
    msg = db.get_message_by_frame_id(can_id)
    return [(f.t, msg.decode(f.data, decode_choices=False)) for f in frames if f.can_id == can_id]


# --------------------------------------------------------------------------- replay


@pytest.fixture(scope="module")
def replay(can_env, shared):
    """Simulate, thin to a rate the guest receives without loss, replay live, record."""
    sim = shared / "sim.log"
    subprocess.run([str(TILTCAN), "simulate", "--scenario", "sigmoid", "--seconds", "6",
                    "--seed", "7", "--quiet", "-o", str(sim)], check=True)
    # PendulumAngle 500 -> 250 Hz, GyroRate 1 kHz -> 250 Hz, AccelXY 1 kHz -> 125 Hz, PotAngle
    # 100 Hz: ~725 frames/s, which the one slow CPU of the guest carries together with
    # canplayer and candump (at ~1,350 frames/s the daemon fell behind there)
    log = shared / "replay.log"
    fps = fr.thin_log(sim, log, {0x100: 2, 0x101: 4, 0x102: 8})
    assert fps <= 800, fps
    job = can_env.run(COMMON + f"""
        start_daemon
        rec
        mark play
        canplayer -I {log} "$CAN=vcan0"
        mark played
        frames_of 200 30 20
        rec_stop
        sigterm_daemon
        decode
    """, timeout=600, name="replay")
    job.check()
    return job, log


def test_replay_decodes_as_users_see_it(replay):
    job, _ = replay
    text = job.text("decoded.txt")
    blocks = fr.decode_blocks(text)
    est = [s for n, s in blocks if n == "TiltEstimate"]
    assert len(est) > 500, job.describe()
    assert "TiltStatus: OK" in text
    # the sigmoid ends at 20 deg: the last estimates say so, in cantools' own words
    last = [float(s["TiltAngle"].split()[0]) for s in est[-10:]]
    assert all(abs(a - 20.0) < 0.5 for a in last), last
    assert all(s["TiltAngle"].endswith(" deg") for s in est)
    for name in ("TiltAlgorithmsA", "TiltAlgorithmsB", "TiltAlgorithmsC", "TiltDiagA", "TiltDiagB",
                 "TiltParamsA", "TiltParamsB", "TiltParamsC"):
        assert f"{name}(" in text, name


def test_every_output_at_its_cycle_time(replay):
    job, _ = replay
    db = fr.database()
    ev = _events(job)
    rec = [f for f in fr.read_log(job.dir / "rec.log") if ev["play"] <= f.t <= ev["played"]]
    bad = {}
    for msg in fr.output_messages(db):
        cycle = msg.cycle_time / 1000.0
        period = fr.median_period(rec, msg.frame_id)
        if abs(period - cycle) > 0.01 * cycle:
            bad[msg.name] = (period, cycle)
    assert not bad, bad


def test_e2e_valid_on_every_output_frame(replay):
    job, _ = replay
    db = fr.database()
    out_ids = {m.frame_id for m in fr.output_messages(db)}
    rec = [f for f in fr.read_log(job.dir / "rec.log") if f.can_id in out_ids]
    assert len(rec) > 1000
    bad = [f for f in rec if not fr.e2e_ok(f.can_id, f.data)]
    assert not bad, bad[:5]
    # and the alive counter runs 0..14 without a gap on each output
    for can_id in out_ids:
        counters = [f.data[1] & 0x0F for f in rec if f.can_id == can_id]
        steps = {(b - a) % 15 for a, b in zip(counters, counters[1:])}
        assert steps == {1}, (hex(can_id), steps)


def test_sigterm_exits_zero_within_one_second(replay):
    job, _ = replay
    st = job.json("sigterm.json")
    assert st["rc"] == 0 and st["seconds"] <= 1.0, st


def test_live_tilt_matches_tiltcan_process(replay, tmp_path):
    job, log = replay
    db = fr.database()
    proc_log = tmp_path / "processed.log"
    subprocess.run([str(TILTCAN), "process", str(log), "-o", str(proc_log)], check=True,
                   capture_output=True)
    played = fr.read_log(log)
    rec = fr.read_log(job.dir / "rec.log")
    # the clocks: the k-th replayed frame of each ID, in the log's and in the guest's time
    offsets = []
    for can_id in fr.INPUT_IDS.values():
        a = [f for f in played if f.can_id == can_id]
        b = [f for f in rec if f.can_id == can_id]
        assert [f.data for f in a] == [f.data for f in b], f"input 0x{can_id:X} lost or altered"
        offsets += [fb.t - fa.t for fa, fb in zip(a, b)]
    offset = statistics.median(offsets)
    live = [(t - offset, v["TiltAngle"]) for t, v in _decoded(db, rec, EST)]
    ref = _decoded(db, fr.read_log(proc_log), EST)
    ref_t = np.array([t for t, _ in ref])
    ref_v = np.array([v["TiltAngle"] for _, v in ref])
    t0, t1 = played[0].t + 0.5, played[-1].t  # after the estimators have their first samples
    err = []
    for t, v in live:
        if t0 <= t <= t1:
            i = int(np.argmin(np.abs(ref_t - t)))  # the processed output due nearest this one
            err.append(v - ref_v[i])
    assert len(err) > 400
    rms = math.sqrt(sum(e * e for e in err) / len(err))
    assert rms <= 0.05, f"live vs process TiltAngle RMS {rms:.4f} deg over {len(err)} outputs"


# --------------------------------------------------------------------------- faults


@pytest.fixture(scope="module")
def faults(can_env, shared):
    db = fr.database()
    # sensors at 250 Hz each; the pendulum encoder goes silent from 2.0 to 3.5 s
    fr.write_log(shared / "stop.log",
                 fr.nominal_sensors(db, 5.0, tilt_deg=5.0, silent={"PendulumAngle": (2.0, 3.5)}))
    fr.write_log(shared / "nominal.log", fr.nominal_sensors(db, 4.0, tilt_deg=-3.0))
    base = (fr.REPO / "config" / "tiltcan.toml").read_text()
    (shared / "base.toml").write_text(base)
    (shared / "slow.toml").write_text(base.replace("estimate_cycle_ms = 0", "estimate_cycle_ms = 20"))
    assert (shared / "slow.toml").read_text() != base
    (shared / "broken.toml").write_text(base.replace("estimate_cycle_ms = 0", "estimate_cycle_ms = -5"))
    job = can_env.run(COMMON + f"""
        D={shared}
        cp "$D/base.toml" "$JOB/tiltcan.toml"
        start_daemon --config "$JOB/tiltcan.toml"
        set +e  # from here on every phase runs; the tests judge what was recorded
        rec
        frames_of 220 3 5

        mark sensors
        canplayer -I "$D/stop.log" "$CAN=vcan0"
        mark sensors_end
        frames_of 220 3 5

        mark flood
        # two foreign IDs (0x7A0, 0x7A1: rec leaves them out) at ~500 frames/s each
        cangen "$CAN" -I 7A0 -L 8 -g 2 -n {FLOOD} -p 5 &
        F1=$!
        cangen "$CAN" -I 7A1 -L 8 -g 2 -n {FLOOD} -p 5 &
        F2=$!
        canplayer -I "$D/nominal.log" "$CAN=vcan0"
        wait $F1 && wait $F2 && mark flood_sent
        frames_of 220 2 5
        mark flood_end

        mark garbage
        for id in 100 101 102 103; do cangen "$CAN" -I $id -L 8 -D r -g 2 -n 50; done
        frames_of 220 3 5
        mark garbage_end
        alive || mark dead_after_garbage

        mark down
        ip link set "$CAN" down
        sleep 1   # the fault lasts a second
        ip link set "$CAN" up
        mark up
        rec
        frames_of 200 1 5
        frames_of 200 50 5
        alive || mark dead_after_down

        mark del
        ip link del "$CAN"
        sleep 1   # the fault lasts a second
        ip link add dev "$CAN" type vcan
        ip link set up "$CAN"
        mark readd
        rec
        frames_of 200 1 5
        frames_of 200 50 5
        alive || mark dead_after_del

        mark hup
        cp "$D/slow.toml" "$JOB/tiltcan.toml"
        kill -HUP "$DAEMON"
        frames_of 200 100 10
        mark hup_end
        cp "$D/broken.toml" "$JOB/tiltcan.toml"
        kill -HUP "$DAEMON"
        frames_of 200 50 10
        mark badhup_end
        alive || mark dead_after_hup

        rec_stop
        sigterm_daemon
    """, timeout=600, name="faults")
    assert "started" in job.text("events.txt"), job.describe()
    return job


def _has_run(values, pattern) -> bool:
    """values, with repeats collapsed, contain pattern contiguously."""
    runs = [v for i, v in enumerate(values) if i == 0 or v != values[i - 1]]
    return any(runs[i:i + len(pattern)] == pattern for i in range(len(runs)))


def _between(frames, ev, a, b):
    return [f for f in frames if ev[a] <= f.t <= ev[b]]


def test_sensor_stopping_and_returning_flags_timeout_and_status(faults):
    db = fr.database()
    ev = _events(faults)
    rec = fr.read_log(faults.dir / "rec.log")
    seg = _between(rec, ev, "sensors", "sensors_end")
    timeouts = [int(v["DiagPendulumTimeout"]) for _, v in _decoded(db, seg, DIAG_A)]
    # 0 while it sends, 1 while silent, 0 again when it returns
    assert _has_run(timeouts, [0, 1, 0]), timeouts
    ok = [int(v["TiltStatus"]) == 0 for _, v in _decoded(db, seg, EST)]
    assert _has_run(ok, [True, False, True]), ok
    # after every sensor stopped: timeouts flagged, status no longer OK
    after = _decoded(db, _between(rec, ev, "sensors_end", "flood"), DIAG_A)
    assert after and after[-1][1]["DiagGyroTimeout"] == 1 and after[-1][1]["DiagAccelTimeout"] == 1


def test_foreign_flood_loses_no_input_frames(faults):
    db = fr.database()
    ev = _events(faults)
    rec = fr.read_log(faults.dir / "rec.log")
    seg = _between(rec, ev, "flood", "flood_end")
    assert "flood_sent" in ev, "cangen did not send its flood"
    inputs = sum(1 for f in seg if f.can_id in fr.INPUT_IDS.values())
    assert inputs >= 2900, inputs  # 4 s of three sensors at 250 Hz, all on the bus
    before = _decoded(db, _between(rec, ev, "sensors_end", "flood"), DIAG_A)[-1][1]
    after = _decoded(db, seg, DIAG_A)[-1][1]
    assert after["DiagFramesLost"] == before["DiagFramesLost"], (before, after)
    assert after["DiagE2EErrors"] == before["DiagE2EErrors"], (before, after)
    # foreign IDs never reach the process (kernel filters), so they are not even counted as invalid
    b_before = _decoded(db, _between(rec, ev, "sensors_end", "flood"), DIAG_B)[-1][1]
    b_after = _decoded(db, seg, DIAG_B)[-1][1]
    assert b_after["DiagInvalidFrames"] == b_before["DiagInvalidFrames"]


def test_garbage_on_every_input_id_is_survived_and_counted(faults):
    db = fr.database()
    ev = _events(faults)
    rec = fr.read_log(faults.dir / "rec.log")
    before = _decoded(db, _between(rec, ev, "flood", "garbage"), DIAG_A)[-1][1]["DiagE2EErrors"]
    after = _decoded(db, _between(rec, ev, "garbage", "garbage_end"), DIAG_A)[-1][1]["DiagE2EErrors"]
    assert after - before >= 150, (before, after)  # 200 random frames; a CRC matches 1 in 256
    est = [f.t for f in _between(rec, ev, "garbage", "garbage_end") if f.can_id == EST]
    assert max(b - a for a, b in zip(est, est[1:])) < 0.05, "outputs stalled under garbage"


@pytest.mark.parametrize("fault,back", [("down", "up"), ("del", "readd")])
def test_outputs_resume_after_link_fault_without_restart(faults, fault, back):
    ev = _events(faults)
    rec = fr.read_log(faults.dir / "rec.log")
    resumed = [f.t for f in rec if f.can_id == EST and f.t > ev[back]]
    assert resumed, f"no TiltEstimate after the link came back ({fault})"
    assert resumed[0] - ev[back] <= 2.0, resumed[0] - ev[back]
    # the same process all along: it never died and exits cleanly at the end
    assert f"dead_after_{fault}" not in ev
    assert faults.json("sigterm.json")["rc"] == 0


def test_sighup_reloads_and_a_bad_reload_keeps_the_old_config(faults):
    ev = _events(faults)
    rec = fr.read_log(faults.dir / "rec.log")
    before = fr.median_period(_between(rec, ev, "readd", "hup"), EST)
    after = fr.median_period([f for f in rec if ev["hup"] + 0.5 <= f.t <= ev["hup_end"]], EST)
    kept = fr.median_period([f for f in rec if ev["hup_end"] + 0.5 <= f.t <= ev["badhup_end"]], EST)
    assert abs(before - 0.010) < 0.0005, before
    assert abs(after - 0.020) < 0.001, after
    assert abs(kept - 0.020) < 0.001, kept
    err = faults.text("run.err")
    assert "estimate_cycle_ms" in err, err[-2000:]


def test_faults_run_ends_with_clean_sigterm(faults):
    st = faults.json("sigterm.json")
    assert st["rc"] == 0 and st["seconds"] <= 1.0, st
