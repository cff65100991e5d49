"""The DBC against the contract, and the codec against tables of known bytes."""

import math
import re
from pathlib import Path

import can
import cantools
import pytest

from tiltcan.errors import DatabaseError, FrameError
from tiltcan.wire import Codec
from tiltcan.wire.contract import INPUT_MESSAGES, OUTPUT_MESSAGES, SPLITTABLE
from tests.wire.test_e2e import reference_crc

DBC = Path(__file__).resolve().parents[2] / "dbc" / "tiltcan.dbc"
SPEC = Path(__file__).resolve().parents[3] / "shared" / "spec" / "can-interface.md"


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(str(DBC), strict=True)


def _frames(db, stem):
    pattern = rf"{stem}[A-Z]?" if stem in SPLITTABLE else stem
    return [m for m in db.messages if re.fullmatch(pattern, m.name)]


def test_every_contract_name_present_with_e2e_header(db):
    for stem, signals in {**INPUT_MESSAGES, **OUTPUT_MESSAGES}.items():
        frames = _frames(db, stem)
        assert frames, stem
        names = {s.name for m in frames for s in m.signals}
        assert set(signals) <= names, (stem, set(signals) - names)
        for m in frames:
            crc, counter = m.get_signal_by_name(f"{m.name}Crc"), m.get_signal_by_name(f"{m.name}Counter")
            assert (crc.start, crc.length) == (0, 8)
            assert (counter.start, counter.length) == (8, 4)
            assert m.length == 8 and not m.is_extended_frame and m.frame_id <= 0x7FF


@pytest.mark.skipif(not SPEC.exists(), reason="shared/spec not beside the project")
def test_contract_table_matches_the_spec_text():
    """The names in wire/contract.py are the ones the spec's tables give."""
    text = SPEC.read_text()
    for stem, signals in {**INPUT_MESSAGES, **OUTPUT_MESSAGES}.items():
        assert f"`{stem}`" in text
        for s in signals:
            assert f"`{s}`" in text, s


def test_units_and_cycle_times(db):
    units = {"deg": ["PendulumAngle", "PotAngle", "TiltAngle", "TiltAccel", "TiltPendulum",
                     "TiltAlg1", "TiltAlg2", "TiltAlg3", "TiltKalman"],
             "deg/s": ["GyroRate", "TiltRate", "DiagGyroBias", "SupervisionCost", "YawRate"],
             "m/s^2": ["AccelX", "AccelY"], "m/s": ["VehicleSpeed"]}
    by_signal = {s.name: s for m in db.messages for s in m.signals}
    for unit, names in units.items():
        for n in names:
            assert by_signal[n].unit == unit, n
    for m in db.messages:
        if m.senders == ["TILTCAN"]:
            assert m.cycle_time and m.cycle_time > 0, m.name
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name} has no comment"
    assert db.get_message_by_name("TiltEstimate").cycle_time == 10


def test_resolution_and_range_meet_the_spec(db):
    by_signal = {s.name: s for m in db.messages for s in m.signals}
    need = {"deg": (0.01, 180), "deg/s": (0.01, 500), "m/s^2": (0.005, 160), "m/s": (0.01, 100)}
    # the spec's own ranges for these signals: YawRate +-250 deg/s, DiagGyroBias +-30 deg/s
    own = {"YawRate": (0.01, 250), "DiagGyroBias": (0.01, 30)}
    for s in by_signal.values():
        if s.unit in need and s.name != "SupervisionCost":
            res, rng = own.get(s.name, need[s.unit])
            assert s.scale <= res, s.name
            raw_max = (1 << (s.length - (1 if s.is_signed else 0))) - 1
            assert raw_max * s.scale >= rng and s.maximum >= rng, s.name


def test_tilt_status_value_table(db):
    choices = db.get_message_by_name("TiltEstimate").get_signal_by_name("TiltStatus").choices
    assert {int(k): str(v) for k, v in choices.items()} == {0: "OK", 1: "DEGRADED", 2: "INVALID", 3: "INIT"}


# Known frames: (message, signals, bytes 1..7) -- layout per the DBC: little-endian,
# counter in byte 1's low nibble, 24-bit signed values at 0.001 deg from byte 2.
KNOWN = [
    ("PendulumAngle", {"PendulumAngle": 12.345}, 3, "03 39 30 00 00 00 00"),
    ("PendulumAngle", {"PendulumAngle": -1.0}, 14, "0E 18 FC FF 00 00 00"),
    ("GyroRate", {"GyroRate": 500.0}, 0, "00 20 A1 07 00 00 00"),
    ("AccelXY", {"AccelX": 9.8066, "AccelY": -0.0001}, 7, "07 12 7F 01 FF FF FF"),  # 98066 = 0x017F12
    ("TiltEstimate", {"TiltStatus": 1, "TiltAngle": 0.001, "TiltRate": -0.002}, 5, "15 01 00 00 FE FF FF"),
    # 16-bit unsigned 0.01 m/s: 1234 = 0x04D2
    ("VehicleSpeed", {"VehicleSpeed": 12.34}, 2, "02 D2 04 00 00 00 00"),
    ("VehicleSpeed", {"VehicleSpeed": 100.0}, 14, "0E 10 27 00 00 00 00"),  # 10000 = 0x2710
    # 16-bit signed 0.01 deg/s: -1910 = 0xF88A, 25000 = 0x61A8
    ("YawRate", {"YawRate": -19.1}, 9, "09 8A F8 00 00 00 00"),
    ("YawRate", {"YawRate": 250.0}, 0, "00 A8 61 00 00 00 00"),
    # DiagTurnCompensation = 2 (NO_INPUTS) in bits 13-14 = byte 1 bits 5-6 (0x40); DiagGyroBias
    # -30 deg/s at 0.001: -30000 = 0x8AD0
    ("TiltDiagB", {"DiagPotTimeout": 0, "DiagTurnCompensation": 2, "DiagGyroBias": -30.0,
                   "DiagInvalidFrames": 0, "DiagBusErrors": 0, "DiagTxDropped": 0}, 3, "43 D0 8A 00 00 00 00"),
    ("TiltDiagB", {"DiagPotTimeout": 1, "DiagTurnCompensation": 1, "DiagGyroBias": 30.0,
                   "DiagInvalidFrames": 0, "DiagBusErrors": 0, "DiagTxDropped": 0}, 0, "30 30 75 00 00 00 00"),
    # shedding bit 12 (0x10 in byte 1), 1234 shed = 0x04D2, 1500 frames/s = 0x05DC,
    # CPU 37.5 % at 0.5 %/bit = 75 = 0x4B, p99 lateness 2.3 ms at 0.1 ms/bit = 23 = 0x17
    ("TiltDiagC", {"DiagShedding": 1, "DiagFramesShed": 1234, "DiagFramesInRate": 1500,
                   "DiagCpuLoad": 37.5, "DiagTickLateP99": 2.3}, 9, "19 D2 04 DC 05 4B 17"),
]


def test_tilt_diag_c_layout(db):
    """TiltDiagC (0x222): 100 ms, E2E header, load figures with SNA when not live."""
    m = db.get_message_by_name("TiltDiagC")
    assert (m.frame_id, m.length, m.cycle_time, m.senders) == (0x222, 8, 100, ["TILTCAN"])
    assert [s.name for s in m.signals][:2] == ["TiltDiagCCrc", "TiltDiagCCounter"]
    for name in ("DiagFramesInRate", "DiagCpuLoad", "DiagTickLateP99"):
        assert "SNA" in {str(v) for v in m.get_signal_by_name(name).choices.values()}, name


def test_tilt_diag_c_not_live_is_sna_and_shed_saturates():
    codec = Codec(DBC)
    msg = codec.encode("TiltDiagC", {"DiagShedding": 0, "DiagFramesShed": 70000, "DiagFramesInRate": math.nan,
                                     "DiagCpuLoad": math.nan, "DiagTickLateP99": math.nan}, 0.0, counter=0)
    assert bytes(msg.data[1:]) == bytes.fromhex("00 FF FF FF FF FF FF")  # 65535 shed (clamped), then SNA


@pytest.mark.parametrize("name, signals, counter, payload", KNOWN)
def test_encode_gives_known_bytes(name, signals, counter, payload):
    codec = Codec(DBC)
    msg = codec.encode(name, signals, timestamp=1.5, counter=counter)
    body = bytes.fromhex(payload)
    assert bytes(msg.data) == bytes([reference_crc(msg.arbitration_id, body)]) + body
    assert msg.timestamp == 1.5 and msg.dlc == 8 and not msg.is_extended_id


@pytest.mark.parametrize("name, signals, counter, payload", KNOWN)
def test_decode_of_known_bytes(name, signals, counter, payload):
    codec = Codec(DBC)
    fid = codec.message(name).frame_id
    body = bytes.fromhex(payload)
    decoded = codec.decode(can.Message(arbitration_id=fid, is_extended_id=False,
                                       data=bytes([reference_crc(fid, body)]) + body))
    assert decoded.name == name and decoded.counter == counter and decoded.crc_ok is True
    for key, value in signals.items():
        assert decoded.values[key] == pytest.approx(value, abs=1e-4)


def test_turn_compensation_value_table_and_vehicle_node(db):
    sig = db.get_message_by_name("TiltDiagB").get_signal_by_name("DiagTurnCompensation")
    assert {int(k): str(v) for k, v in sig.choices.items()} == {0: "OFF", 1: "ACTIVE", 2: "NO_INPUTS"}
    assert (sig.start, sig.length) == (13, 2)
    for name, fid in (("VehicleSpeed", 0x104), ("YawRate", 0x105)):
        m = db.get_message_by_name(name)
        assert m.frame_id == fid and m.senders == ["VEHICLE"]
    bias = db.get_message_by_name("TiltDiagB").get_signal_by_name("DiagGyroBias")
    assert bias.is_signed and bias.length == 16 and 32767 * bias.scale >= 30.0


def test_encode_auto_counter_wraps_14_to_0_with_valid_crc():
    codec = Codec(DBC)
    counters = []
    for i in range(16):
        msg = codec.encode("TiltEstimate", {"TiltStatus": 0, "TiltAngle": 1.0, "TiltRate": 0.0}, float(i))
        counters.append(msg.data[1] & 0x0F)
        assert msg.data[0] == reference_crc(msg.arbitration_id, bytes(msg.data[1:]))
    assert counters == list(range(15)) + [0]


def test_non_finite_estimates_are_sent_as_sna_and_out_of_range_clamped():
    codec = Codec(DBC)
    msg = codec.encode("TiltEstimate", {"TiltStatus": 2, "TiltAngle": math.nan, "TiltRate": 1e9}, 0.0, counter=0)
    assert bytes(msg.data[2:5]) == bytes.fromhex("000080")  # raw -2^23: the SNA value
    assert int.from_bytes(msg.data[5:8], "little", signed=True) * 0.001 == pytest.approx(2000.0)


def _protected(fid: int, body: bytes) -> bytes:
    return bytes([reference_crc(fid, body)]) + body


@pytest.mark.parametrize("data, reason", [
    (b"\x00" * 5, "DLC 5"),
    (_protected(0x100, bytes.fromhex("00 00 00 80 00 00 00")), "is SNA"),
    (_protected(0x100, bytes.fromhex("00 40 42 0F 00 00 00")), "outside"),  # 1000 deg
])
def test_decode_rejects_with_a_reason(data, reason):
    codec = Codec(DBC)
    with pytest.raises(FrameError, match=reason):
        codec.decode(can.Message(arbitration_id=0x100, is_extended_id=False, data=data))


def test_e2e_is_judged_before_the_values():
    """Garbage (wrong CRC, absurd value) is an E2E failure, not a range error; with
    E2E not verified (a sensor without E2E) the same values are range-checked."""
    codec = Codec(DBC)
    garbage = can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes.fromhex("00 00 00 40 42 0F 00 00"))
    decoded = codec.decode(garbage)
    assert decoded.crc_ok is False and decoded.values == {}
    with pytest.raises(FrameError, match="outside"):
        codec.decode(garbage, verify_e2e=False)


def test_decode_rejects_unknown_extended_and_remote():
    codec = Codec(DBC)
    for msg in (can.Message(arbitration_id=0x7AB, is_extended_id=False, data=bytes(8)),
                can.Message(arbitration_id=0x100, is_extended_id=True, data=bytes(8)),
                can.Message(arbitration_id=0x100, is_extended_id=False, is_remote_frame=True, dlc=8)):
        with pytest.raises(FrameError):
            codec.decode(msg)


def test_a_dbc_missing_a_contract_signal_is_named(tmp_path):
    broken = tmp_path / "broken.dbc"
    broken.write_text(DBC.read_text().replace("TiltKalman", "TiltKalmann"))
    with pytest.raises(DatabaseError, match="TiltAlgorithms.TiltKalman missing"):
        Codec(broken)


def test_a_missing_dbc_is_a_clear_error(tmp_path):
    with pytest.raises(DatabaseError, match="no such file"):
        Codec(tmp_path / "nope.dbc")
