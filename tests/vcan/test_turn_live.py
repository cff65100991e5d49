"""`tiltcan run` on real SocketCAN in a turn: VehicleSpeed and YawRate replayed with
can-utils, DiagTurnCompensation ACTIVE, then NO_INPUTS (and DEGRADED) when the speed
node falls silent at 10 m/s, with the default `estimation.turn.enabled = "auto"`. One daemon
run; cantools decodes what candump recorded."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from . import frames as fr
from .scripts import COMMON

pytestmark = [pytest.mark.vcan, pytest.mark.timeout(900)]

TILTCAN = Path(sys.executable).parent / "tiltcan"
EST, DIAG_B, SPEED, YAW = 0x200, 0x221, 0x104, 0x105
CUT_S = 7.0  # log time at which the speed node stops (the turn scenario is at 10 m/s from 4.5 s)


@pytest.fixture(scope="module")
def turn_replay(can_env, shared):
    sim = shared / "turn.log"
    subprocess.run([str(TILTCAN), "simulate", "--scenario", "turn", "--seconds", "10", "--seed", "3",
                    "--quiet", "-o", str(sim)], check=True)
    # thinned to ~260 frames/s (PendulumAngle and GyroRate 62.5 Hz, AccelXY 31 Hz, YawRate and
    # VehicleSpeed 50 Hz): at ~410 frames/s the guest's daemon fell behind from the 4th second
    # with the host's load average at 10 (TiltEstimate at 47/s)
    thin = shared / "turn-thin.log"
    fps = fr.thin_log(sim, thin, {0x100: 8, 0x101: 16, 0x102: 32, YAW: 2})
    assert fps <= 270, fps
    # (the |f| plausibility check is off here: a 2 s mean of 31 Hz samples of ride vibration
    # scatters by ~0.25 m/s^2, its threshold; at the accelerometer's 1 kHz it is 0.08)
    frames = fr.read_log(thin)
    t0 = frames[0].t
    log = shared / "turn-cut.log"
    fr.write_log(log, [f for f in frames if not (f.can_id == SPEED and f.t - t0 > CUT_S)])
    job = can_env.run(COMMON + f"""
        start_daemon --set estimation.turn.max_force_mismatch=0 \\
            --set inputs.speed.deadline_s=0.25 --set inputs.yaw.deadline_s=0.25 --set estimation.turn.stale_s=0.25
        rec
        mark play
        canplayer -I {log} "$CAN=vcan0"
        mark played
        rec_stop
        sigterm_daemon
        decode
    """, timeout=600, name="turn")
    job.check()
    return job


def _events(job) -> dict[str, float]:
    return {n: float(t) for n, t in (line.split() for line in (job.dir / "events.txt").read_text().splitlines())}


def test_turn_compensation_active_then_no_inputs_when_speed_stops(turn_replay):
    job = turn_replay
    db = fr.database()
    rec = fr.read_log(job.dir / "rec.log")
    speed = [f.t for f in rec if f.can_id == SPEED]
    assert speed, job.describe()
    first, last = speed[0], speed[-1]
    played = _events(job)["played"]
    diag = db.get_message_by_frame_id(DIAG_B)
    est = db.get_message_by_frame_id(EST)
    turn = [(f.t, diag.decode(f.data, decode_choices=False)["DiagTurnCompensation"]) for f in rec if f.can_id == DIAG_B]
    status = [(f.t, est.decode(f.data, decode_choices=False)["TiltStatus"]) for f in rec if f.can_id == EST]
    while_sent = [v for t, v in turn if first + 3.0 <= t <= last - 0.3]
    assert len(while_sent) > 20, job.describe()
    assert while_sent.count(1) >= 0.9 * len(while_sent), while_sent  # ACTIVE
    after = [v for t, v in turn if last + 0.6 <= t <= played - 0.1]
    assert len(after) >= 15 and set(after) == {2}, after  # NO_INPUTS
    degraded = [v for t, v in status if last + 0.6 <= t <= played - 0.1]
    assert len(degraded) >= 100, len(degraded)
    assert 0 not in degraded and degraded.count(1) >= 0.9 * len(degraded), degraded  # never OK: DEGRADED
    # and in cantools' own words, as a user decoding the recording sees it
    text = job.text("decoded.txt")
    assert "DiagTurnCompensation: ACTIVE" in text and "DiagTurnCompensation: NO_INPUTS" in text
    assert job.json("sigterm.json")["rc"] == 0
