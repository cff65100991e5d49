"""The J1939 and CANopen output profiles on real SocketCAN (issue 22), against real peers:
a J1939 ECU on the kernel's J1939 stack and a ``canopen`` master, each in its own process;
candump records the bus, ``python -m cantools decode`` reads it with the shipped J1939 DBC.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

import pytest

from . import frames as fr
from .scripts import COMMON

pytestmark = [pytest.mark.vcan, pytest.mark.timeout(900)]

HERE = Path(__file__).parent
PY = Path(sys.executable)
EST = 0x200
SSI2 = lambda sa: 0x0CF02900 | sa  # noqa: E731
CLAIM = lambda sa: 0x18EEFF00 | sa  # noqa: E731
DM1 = lambda sa: 0x18FECA00 | sa  # noqa: E731
CONTENDER = "0000000000000001"  # a NAME below tiltcan's default 0x8000000000000000: higher priority
CONTENDER_BYTES = int(CONTENDER, 16).to_bytes(8, "little")  # as the Address Claimed PGN carries it
RATES = {"PendulumAngle": 100.0, "GyroRate": 100.0, "AccelXY": 100.0}
TILT = 7.5


def _tilt_angles(db, frames):
    msg = db.get_message_by_frame_id(EST)
    return [(f.t, msg.decode(f.data, decode_choices=False)) for f in frames if f.can_id == EST]


def _last_before(series, t):
    best = None
    for ts, v in series:
        if ts > t:
            break
        best = v
    return best


def _roll(data: bytes) -> float | None:
    raw = int.from_bytes(data[3:6], "little")
    return None if raw > 0xFAFFFF else raw / 32768.0 - 250.0


@pytest.fixture(scope="module")
def j1939_run(can_env, shared):
    db = fr.database()
    # steady tilt; the gyro stops at 7 s: an input timeout (TiltStatus INVALID)
    sensors = shared / "j1939_sensors.log"
    fr.write_log(sensors, fr.nominal_sensors(db, 9.0, TILT, silent={"GyroRate": (7.0, 9.5)}, rates=RATES))
    short = shared / "j1939_short.log"
    fr.write_log(short, fr.nominal_sensors(db, 3.0, TILT, rates=RATES))
    job = can_env.run(COMMON + f"""
        rec
        start_daemon --set profiles.j1939.enabled=true
        canplayer -I {sensors} "$CAN=vcan0" & PLAY=$!
        sleep 2
        mark request
        "$VBIN/python" {HERE / 'j1939_ecu.py'} "$CAN" request "$JOB/request.json"
        sleep 1
        mark contend
        "$VBIN/python" {HERE / 'j1939_ecu.py'} "$CAN" contend {CONTENDER} 0xE2
        wait $PLAY
        sleep 1.5
        rec_stop
        sigterm_daemon
        mv "$JOB/rec.log" "$JOB/next.log"; mv "$JOB/run.err" "$JOB/next.err"; rm -f "$RECDIR/rec.log"
        # the same with on_lost = silent
        rec
        start_daemon --set profiles.j1939.enabled=true --set profiles.j1939.on_lost=silent
        canplayer -I {short} "$CAN=vcan0" & PLAY=$!
        sleep 1
        "$VBIN/python" {HERE / 'j1939_ecu.py'} "$CAN" contend {CONTENDER} 0xE2
        wait $PLAY
        sleep 0.5
        rec_stop
        sigterm_daemon
        mv "$JOB/rec.log" "$JOB/silent.log"; mv "$JOB/run.err" "$JOB/silent.err"
        "$VBIN/python" -m cantools decode --single-line -m 0x3FFFF00 "$REPO/dbc/tiltcan_j1939.dbc" \
            < "$JOB/next.log" > "$JOB/decoded.txt"
    """, timeout=800, name="j1939")
    job.check()
    return job, db


def test_j1939_claim_request_ssi2_contention_timeout(j1939_run):
    job, db = j1939_run
    rec = fr.read_log(job.dir / "next.log")
    figures: dict[str, object] = {}
    # the claim, visible with candump
    claims = [f for f in rec if f.can_id == CLAIM(0xE2) and f.data == bytes.fromhex("0000000000000080")]
    assert claims, job.describe()
    # the kernel-J1939 ECU's Request for SSI2 and the NACK of an unknown PGN
    req = json.loads((job.dir / "request.json").read_text())
    assert req["ssi2"] is not None and req["ssi2"]["from"] == 0xE2, req
    assert req["nack"] is not None and req["nack"]["data"] == "01ffffff21eefe00", req
    assert req["global_unknown"] is None, req
    figures["request_answer_ms"] = round(1000 * req["ssi2"]["after_s"], 1)
    # SSI2 every 10 ms, roll = TiltAngle within the resolution
    contended = next(f.t for f in rec if f.can_id == CLAIM(0xE2) and f.data == CONTENDER_BYTES)
    ssi2 = [f for f in rec if f.can_id == SSI2(0xE2)]
    gaps = sorted(b.t - a.t for a, b in zip(ssi2, ssi2[1:]))
    figures["ssi2_frames_from_E2"] = len(ssi2)
    figures["ssi2_period_median_ms"] = round(1000 * statistics.median(gaps), 3)
    figures["ssi2_period_p99_ms"] = round(1000 * gaps[int(0.99 * (len(gaps) - 1))], 3)
    assert abs(statistics.median(gaps) - 0.010) < 0.001, figures
    tilt = _tilt_angles(db, rec)
    worst = 0.0
    for f in ssi2:
        est = _last_before(tilt, f.t)
        roll = _roll(f.data)
        if est is None or roll is None or est["TiltStatus"] > 1:
            continue
        worst = max(worst, abs(roll - est["TiltAngle"]))
    figures["ssi2_roll_vs_tiltangle_max_deg"] = worst
    assert worst <= 1 / 32768 + 0.0005 + 1e-9, figures
    text = (job.dir / "decoded.txt").read_text()
    assert "SSI2(PitchExtRange" in text and "RollFigureOfMerit: FullyFunctional" in text
    # contention: nothing from 0xE2 after the contender's claim; 0xE3 claimed, SSI2 from it 250 ms later
    assert not [f for f in ssi2 if f.t > contended], figures
    new_claim = next(f.t for f in rec if f.can_id == CLAIM(0xE3))
    first_e3 = next(f.t for f in rec if f.can_id == SSI2(0xE3))
    figures["moved_to_E3_after_ms"] = round(1000 * (new_claim - contended), 1)
    figures["ssi2_from_E3_after_claim_ms"] = round(1000 * (first_e3 - new_claim), 1)
    assert first_e3 - new_claim >= 0.25 - 1e-3
    err = (job.dir / "next.err").read_text()
    assert "lost to NAME 0x0000000000000001; claiming 0xE3" in err, err[-2000:]
    # the gyro's timeout: figure of merit "not available", DM1 with SPN 520193 FMI 9
    late = [f for f in rec if f.can_id == SSI2(0xE3) and f.data[6] >> 6 == 3]
    assert late and late[-1].data[3:6] == b"\xff\xff\xff"
    dm1 = [f for f in rec if f.can_id == DM1(0xE3) and f.data[0] == 0x04]
    assert dm1 and dm1[-1].data[2:5] == bytes.fromhex("01f0e9"), [f.data.hex() for f in dm1]
    gyro_stop = next(f.t for f in reversed(rec) if f.can_id == 0x101)
    print("DM1 from 0xE3 after the gyro stopped:", [(round(f.t - gyro_stop, 3), f.data.hex()) for f in rec
                                                    if f.can_id == DM1(0xE3) and f.t > gyro_stop - 1.5])
    # (a stalled guest can starve the inputs earlier too: the first "not available" after the stop)
    first_na = next(f.t for f in late if f.t >= gyro_stop)
    figures["fom_na_after_gyro_stop_ms"] = round(1000 * (first_na - gyro_stop), 1)
    figures["dm1_after_gyro_stop_ms"] = round(1000 * (dm1[0].t - gyro_stop), 1)
    print("J1939 figures:", json.dumps(figures))
    (job.dir / "figures.json").write_text(json.dumps(figures))


def test_j1939_silent_on_lost(j1939_run):
    job, _ = j1939_run
    rec = fr.read_log(job.dir / "silent.log")
    contended = next(f.t for f in rec if f.can_id == CLAIM(0xE2) and f.data == CONTENDER_BYTES)
    cannot = [f for f in rec if f.can_id == CLAIM(0xFE)]
    assert cannot and cannot[0].t >= contended
    # the claim is seen when the loop next reads the bus: a frame already on its way out then
    # (the tick in progress, within one 10 ms cycle) may still leave; none after that
    after = [f.t - contended for f in rec if f.t > contended and f.can_id > 0x7FF and f.can_id & 0xFF == 0xE2]
    print("silent: J1939 frames from 0xE2 after the contender's claim, s:", after)
    assert all(dt < 0.010 for dt in after) and len(after) <= 2, after
    assert any(f.can_id == EST for f in rec if f.t > contended + 0.5)  # tiltcan's own frames go on
    err = (job.dir / "silent.err").read_text()
    assert "cannot claim an address: J1939 output stopped" in err, err[-2000:]


@pytest.fixture(scope="module")
def canopen_run(can_env, shared):
    db = fr.database()
    sensors = shared / "canopen_sensors.log"
    fr.write_log(sensors, fr.nominal_sensors(db, 10.0, TILT, rates=RATES))
    args = ("--set profiles.canopen.enabled=true --set profiles.canopen.heartbeat_ms=500 "
            "--set profiles.canopen.event_timer_ms=20 --set \"profiles.canopen.store_file=$RECDIR/can.canopen.toml\"")
    job = can_env.run(COMMON + f"""
        rec
        start_daemon {args}
        canplayer -l i -I {sensors} "$CAN=vcan0" & PLAY=$!
        sleep 2
        mark master1
        "$VBIN/python" {HERE / 'canopen_master.py'} "$CAN" 10 "$JOB/master1.json" phase1
        cansend "$CAN" 60A#401060
        sleep 0.2
        sigterm_daemon
        mv "$JOB/run.err" "$JOB/run1.err"
        mark restart
        start_daemon {args}
        sleep 1
        "$VBIN/python" {HERE / 'canopen_master.py'} "$CAN" 10 "$JOB/master2.json" phase2
        kill $PLAY
        rec_stop
        sigterm_daemon
        cp "$RECDIR/can.canopen.toml" "$JOB/" || true
    """, timeout=800, name="canopen")
    job.check()
    return job, db


def test_canopen_master(canopen_run):
    job, db = canopen_run
    m1 = json.loads((job.dir / "master1.json").read_text())
    m2 = json.loads((job.dir / "master2.json").read_text())
    rec = fr.read_log(job.dir / "rec.log")
    tilt = _tilt_angles(db, rec)
    figures: dict[str, object] = {}
    assert m1["eds"].endswith("tiltcan/profiles/canopen/tiltcan410.eds")
    assert m1["device_type"] & 0xFFFF == 410 and m1["resolution"] == 10
    assert abs(m1["slope"] * 0.01 - TILT) < 0.2, m1
    beats = m1["heartbeats"]
    gaps = [b - a for a, b in zip(beats, beats[1:])]
    figures["heartbeat_period_ms"] = round(1000 * statistics.median(gaps), 2)
    assert abs(statistics.median(gaps) - 0.5) < 0.01 and m1["heartbeat_state"] == "7f", m1
    # TPDO1 at the 20 ms event timer while operational, none while stopped
    tp = [f for f in rec if f.can_id == 0x18A]
    tgaps = sorted(b.t - a.t for a, b in zip(tp, tp[1:]) if b.t - a.t < 0.5)
    figures["tpdo_frames_operational"] = len(m1["tpdo_operational"])
    figures["tpdo_period_median_ms"] = round(1000 * statistics.median(tgaps), 3)
    # the master's own count in its 1 s window depends on the guest's scheduling (34-49 seen on a
    # loaded host); the period is judged on the recording
    assert abs(statistics.median(tgaps) - 0.020) < 0.001 and 20 <= len(m1["tpdo_operational"]) <= 55, figures
    assert m1["tpdo_stopped"] == 0
    worst = 0.0
    for f in tp:
        est = _last_before(tilt, f.t)
        if est is not None and est["TiltStatus"] <= 1:
            worst = max(worst, abs(int.from_bytes(f.data[:2], "little", signed=True) * 0.01 - est["TiltAngle"]))
    figures["tpdo_slope_vs_tiltangle_max_deg"] = round(worst, 5)
    assert worst <= 0.005 + 0.0005 + 1e-9, figures
    # the preset is the set-zero: TiltAngle moves to it and keeps it after a restart
    assert m1["slope_after_preset"] == 1000 and m2["slope"] in (999, 1000, 1001), (m1, m2)
    assert m2["offset"] == m1["offset_after_preset"], (m1, m2)
    boot_ups = [f.t for f in rec if f.can_id == 0x70A and f.data == b"\x00"]
    assert len(boot_ups) == 2, boot_ups
    t_restart = boot_ups[1]
    after = [v["TiltAngle"] for t, v in tilt if t > t_restart + 1.0 and v["TiltStatus"] <= 1]
    figures["tiltangle_after_restart_deg"] = round(statistics.median(after), 4)
    assert abs(statistics.median(after) - 10.0) < 0.02, figures
    assert "mount_offset" in (job.dir / "can.canopen.toml").read_text()
    # bad input: abort codes, and the server still answers
    assert (m1["unknown_object"], m1["no_subindex"], m1["oversized"], m1["read_only"]) == \
        ("0x06020000", "0x06090011", "0x06070012", "0x06010002"), m1
    assert m1["still_answers"] == m1["device_type"]
    assert any(f.can_id == 0x58A and f.data.hex() == "8010600001000405" for f in rec)  # the 3-byte request
    assert "Traceback" not in (job.dir / "run1.err").read_text()
    print("CANopen figures:", json.dumps(figures))
    (job.dir / "figures.json").write_text(json.dumps(figures))
