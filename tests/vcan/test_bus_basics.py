"""can-utils on the real bus: cansend/candump, canplayer of a log written with python-can +
cantools + E2E, and `python -m cantools decode` of the recording."""

from __future__ import annotations

import pytest

from . import frames as fr

# the module's guest boots in the first test: allow for it
pytestmark = [pytest.mark.vcan, pytest.mark.timeout(900)]


def test_candump_records_what_cansend_sends(can_env):
    r = can_env.run("""
        candump -L "$CAN" > "$JOB/rec.log" &
        # candump is listening once it holds a CAN_RAW socket
        for i in $(seq 200); do ls -l /proc/$!/fd | grep -q socket && break; sleep 0.05; done
        cansend "$CAN" 123#11223344
        cansend "$CAN" 7FF#
        cansend "$CAN" 100#A903112233445566
        for i in $(seq 200); do [ "$(wc -l < "$JOB/rec.log")" -ge 3 ] && break; sleep 0.05; done
        kill %1
    """, timeout=60, name="cansend")
    r.check()
    lines = (r.dir / "rec.log").read_text().splitlines()
    assert [ln.split(" ", 1)[1] for ln in lines] == [
        f"{can_env.channel} 123#11223344", f"{can_env.channel} 7FF#", f"{can_env.channel} 100#A903112233445566",
    ], r.describe()


def test_canplayer_replays_a_python_can_log_and_cantools_decodes_it(can_env, shared):
    db = fr.database()
    frames = fr.nominal_sensors(db, seconds=0.4, tilt_deg=12.5,
                                rates={"PendulumAngle": 100.0, "GyroRate": 100.0, "AccelXY": 50.0})
    log = shared / "handmade.log"
    fr.write_log(log, frames)
    r = can_env.run(f"""
        candump -L "$CAN" > "$JOB/rec.log" &
        for i in $(seq 200); do ls -l /proc/$!/fd | grep -q socket && break; sleep 0.05; done
        canplayer -I {log} "$CAN=vcan0"
        for i in $(seq 200); do [ "$(wc -l < "$JOB/rec.log")" -ge {len(frames)} ] && break; sleep 0.05; done
        kill %1
        "$VBIN/python" -m cantools decode --single-line "$REPO/dbc/tiltcan.dbc" < "$JOB/rec.log" > "$JOB/decoded.txt"
    """, timeout=120, name="canplayer")
    r.check()
    rec = fr.read_log(r.dir / "rec.log")
    assert [(f.can_id, f.data) for f in rec] == [(f.can_id, f.data) for f in frames]
    assert all(fr.e2e_ok(f.can_id, f.data) for f in rec)
    text = r.text("decoded.txt")
    assert "PendulumAngle(PendulumAngleCrc: " in text
    assert "PendulumAngle: 12.5 deg)" in text
    assert "AccelXY(" in text and "AccelY: 9.5" in text  # g cos(12.5 deg) = 9.574
    blocks = fr.decode_blocks(text)
    assert len(blocks) == len(frames)
    counters = [int(s["PendulumAngleCounter"]) for n, s in blocks if n == "PendulumAngle"]
    assert counters == [i % 15 for i in range(40)]


def test_canplayer_replays_a_tiltcan_simulate_log_unchanged(can_env, shared):
    """Issue 3, acceptance 3: the simulator's own .log (not a re-written one) replays
    with canplayer and decodes with `python -m cantools decode`. canplayer -g 2 paces
    the frames 2 ms apart (500 frames/s, well inside what the guest carries) instead
    of at the log's own rate; what is replayed is the file as `tiltcan simulate` wrote it."""
    import subprocess
    import sys

    log = shared / "simulated.log"
    subprocess.run([sys.executable, "-m", "tiltcan", "simulate", "--scenario", "sigmoid",
                    "--seconds", "0.25", "--seed", "4", "--no-truth", "--quiet", "-o", str(log)],
                   check=True, timeout=120)
    sent = fr.read_log(log)
    assert len(sent) > 300
    r = can_env.run(f"""
        candump -L "$CAN" > "$JOB/rec.log" &
        for i in $(seq 200); do ls -l /proc/$!/fd | grep -q socket && break; sleep 0.05; done
        canplayer -g 2 -I {log} "$CAN=vcan0"
        for i in $(seq 400); do [ "$(wc -l < "$JOB/rec.log")" -ge {len(sent)} ] && break; sleep 0.05; done
        kill %1
        "$VBIN/python" -m cantools decode --single-line "$REPO/dbc/tiltcan.dbc" < "$JOB/rec.log" > "$JOB/decoded.txt"
    """, timeout=180, name="canplayer-sim")
    r.check()
    rec = fr.read_log(r.dir / "rec.log")
    assert [(f.can_id, f.data) for f in rec] == [(f.can_id, f.data) for f in sent], r.describe()
    assert all(fr.e2e_ok(f.can_id, f.data) for f in rec)
    names = {n for n, _ in fr.decode_blocks(r.text("decoded.txt"))}
    assert {"PendulumAngle", "GyroRate", "AccelXY", "PotAngle"} <= names
