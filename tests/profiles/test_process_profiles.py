"""`tiltcan process` with the J1939 and CANopen profiles: their frames in the output log, the
input log's Requests and SDO answered at their times, SSI2 and TPDO1 carrying the TiltAngle
that tiltcan's own TiltEstimate sends in the same tick."""

from pathlib import Path

import can
import pytest

from tests.vcan import frames as fr
from tiltcan.cli import main


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("process")
    db = fr.database()
    sensors = fr.nominal_sensors(db, 3.0, 4.2, rates={"PendulumAngle": 100.0, "GyroRate": 100.0,
                                                       "AccelXY": 100.0}, silent={"GyroRate": (2.5, 3.5)})
    log = d / "in.log"
    fr.write_log(log, sensors)
    extra = [  # a J1939 ECU at 0x21 and a CANopen master, recorded in the same log
        can.Message(timestamp=1.0005, arbitration_id=0x18EAE221, is_extended_id=True, data=b"\x29\xf0\x00"),
        can.Message(timestamp=1.0105, arbitration_id=0x18EAE221, is_extended_id=True, data=b"\xee\xfe\x00"),
        can.Message(timestamp=1.2, arbitration_id=0x000, is_extended_id=False, data=b"\x01\x0a"),
        can.Message(timestamp=1.3, arbitration_id=0x60A, is_extended_id=False, data=bytes.fromhex("4000100000000000")),
    ]
    msgs = sorted(list(can.CanutilsLogReader(str(log))) + extra, key=lambda m: m.timestamp)
    with can.CanutilsLogWriter(str(log), channel="vcan0") as w:
        for m in msgs:
            w.on_message_received(m)
    out = d / "out.log"
    assert main(["process", str(log), "-o", str(out), "--quiet", "--set", "profiles.j1939.enabled=true",
                 "--set", "profiles.canopen.enabled=true"]) == 0
    return list(can.CanutilsLogReader(str(out)))


def test_ssi2_and_tpdo_carry_tiltangle(outputs):
    db = fr.database()
    est = db.get_message_by_frame_id(0x200)
    last, pairs_j, pairs_c = None, [], []
    for m in outputs:
        if m.arbitration_id == 0x200 and not m.is_extended_id:
            last = est.decode(bytes(m.data), decode_choices=False)
        elif m.arbitration_id == 0x0CF029E2 and last is not None and last["TiltStatus"] == 0:
            pairs_j.append((int.from_bytes(m.data[3:6], "little") / 32768 - 250, last["TiltAngle"]))
        elif m.arbitration_id == 0x18A and last is not None and last["TiltStatus"] == 0:
            pairs_c.append((int.from_bytes(m.data[:2], "little", signed=True) * 0.01, last["TiltAngle"]))
    assert len(pairs_j) > 150 and len(pairs_c) > 100
    assert max(abs(a - b) for a, b in pairs_j) <= 1 / 32768 + 0.0005
    assert max(abs(a - b) for a, b in pairs_c) <= 0.005 + 0.0005


def test_answers_and_timeout(outputs):
    ids = [(round(m.timestamp, 4), m.arbitration_id, bytes(m.data).hex()) for m in outputs]
    assert any(t == 1.0005 and c == 0x0CF029E2 for t, c, _ in ids)  # the Request for SSI2
    assert (1.0105, 0x18E8FFE2, "01ffffff21eefe00") in ids  # NACK of PGN 65262
    assert (1.3, 0x58A, "43001000" + "9a010100") in ids  # SDO upload of 0x1000
    assert not any(c == 0x18A and t < 1.2 for t, c, _ in ids)  # TPDO1 only once operational
    dm1 = [(t, d) for t, c, d in ids if c == 0x18FECAE2 and t > 2.5]
    assert dm1 and dm1[0][1].startswith("04ff01f0e9") and dm1[0][0] < 2.6  # gyro timeout, at once
    assert any(c == 0x8A and d.startswith("001001") for t, c, d in ids if t > 2.5)  # EMCY generic, reg 0x01


def test_tiltcan_frames_off(tmp_path):
    log = tmp_path / "in.log"
    fr.write_log(log, fr.nominal_sensors(fr.database(), 1.0, 2.0))
    out = tmp_path / "out.log"
    assert main(["process", str(log), "-o", str(out), "--quiet", "--set", "profiles.tiltcan=false",
                 "--set", "profiles.j1939.enabled=true"]) == 0
    ids = {m.arbitration_id for m in can.CanutilsLogReader(str(out))}
    assert 0x0CF029E2 in ids and not any(i < 0x800 for i in ids)
