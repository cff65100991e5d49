"""Vehicle frames -> role values, against bytes worked out by hand from the DBCs' layouts
and frames packed by opendbc's CANPacker (another implementation of the same DBC)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tiltcan.config import load_settings
from tiltcan.vehicle.decode import CHECKSUM, COUNTER, INVALID, QUALITY, Rejected
from tiltcan.vehicle.wiring import wiring

ROOT = Path(__file__).resolve().parents[2]
NAN = math.nan


@pytest.fixture(scope="module")
def vw():
    return wiring(load_settings(ROOT / "config" / "vehicles" / "vw_mqb.toml")).input_map


@pytest.fixture(scope="module")
def j1939():
    return wiring(load_settings(ROOT / "config" / "vehicles" / "j1939.toml")).input_map


def _esp02(gier: float, vz: int, qbit: int = 0, counter: int = 0) -> bytes:
    from opendbc.can import CANPacker

    return bytes(CANPacker("vw_mqb").pack(0x101, {"ESP_Gierrate": gier, "ESP_VZ_Gierrate": vz,
                                                  "ESP_QBit_Gierrate": qbit, "COUNTER": counter}))


def test_esp02_layout_by_hand_and_sign_from_the_direction_bit(vw) -> None:
    data = _esp02(12.34, 1)
    # ESP_Gierrate 40|14 (0.01 deg/s): raw 1234 = 0x4D2 -> byte 5 0xD2, byte 6 low 6 bits 0x04;
    # ESP_VZ_Gierrate bit 54 = byte 6 bit 6; COUNTER 8|4 in byte 1's low nibble
    assert data[5] == 0xD2 and data[6] == 0x44 and data[1] & 0x0F == 0
    (yaw,) = vw.vehicle_routes(0x101, False)
    values, lost = yaw.decode_data(data, 0.0, NAN)
    assert values == {"YawRate": pytest.approx(-12.34)} and lost == 0
    yaw.counter.reset()
    values, _ = yaw.decode_data(_esp02(12.34, 0), 0.0, NAN)
    assert values == {"YawRate": pytest.approx(12.34)}


def test_esp21_speed_in_kmh_to_ms(vw) -> None:
    from opendbc.can import CANPacker

    data = bytes(CANPacker("vw_mqb").pack(0xFD, {"ESP_v_Signal": 36.0, "COUNTER": 3}))
    assert data[4] | data[5] << 8 == 3600  # ESP_v_Signal 32|16, 0.01 km/h
    (speed,) = vw.vehicle_routes(0xFD, False)
    assert speed.decode_data(data, 0.0, NAN)[0] == {"VehicleSpeed": pytest.approx(10.0)}


def test_esp02_rejections_by_reason(vw) -> None:
    (yaw,) = vw.vehicle_routes(0x101, False)
    yaw.counter.reset()
    good = _esp02(5.0, 0, counter=4)
    yaw.decode_data(good, 1.00, 0.01)
    bad_crc = bytes([good[0] ^ 1]) + good[1:]
    cases = [
        (bad_crc, 1.01, CHECKSUM),
        (_esp02(5.0, 0, counter=4), 1.02, COUNTER),      # frozen: the same counter again
        (_esp02(5.0, 0, counter=11), 1.03, COUNTER),     # a jump 10 ms cannot explain
        (_esp02(5.0, 0, qbit=1, counter=12), 1.04, QUALITY),
        (_esp02(163.83, 0, counter=13), 1.05, INVALID),  # raw 0x3FFF: no value
        (good[:7], 1.06, INVALID),                       # truncated
    ]
    for data, t, reason in cases:
        with pytest.raises(Rejected) as info:
            yaw.decode_data(data, t, 0.01)
        assert info.value.counter == reason, (data.hex(), info.value.reason)
    values, lost = yaw.decode_data(_esp02(5.0, 0, counter=0), 1.07, 0.01)  # 13 -> 0 (mod 16) after 2 periods
    assert values["YawRate"] == pytest.approx(5.0) and lost == 2


def test_a_silent_sender_is_not_a_frozen_one(vw) -> None:
    (yaw,) = vw.vehicle_routes(0x101, False)
    yaw.counter.reset()
    yaw.decode_data(_esp02(1.0, 0, counter=5), 2.0, 0.01)
    # 16 periods of silence, the counter back where it was: a lap of frames lost, not frozen
    values, lost = yaw.decode_data(_esp02(1.0, 0, counter=5), 2.16, 0.01)
    assert lost == 15


def test_j1939_matches_the_pgn_whatever_priority_and_checks_source_address(j1939) -> None:
    vdc2 = bytes.fromhex("7f7d00a4807f7d7d")  # SPN 1808 raw 0x80A4 = 32932: 32932 / 8192 - 3.92 = 0.1 rad/s
    for can_id in (0x18F0090B, 0x0CF0090B):
        (yaw,) = j1939.vehicle_routes(can_id, True)
        yaw.counter = None
        assert yaw.decode_data(vdc2, 0.0, NAN)[0]["YawRate"] == pytest.approx(math.degrees(32932 / 8192 - 3.92))
    assert j1939.vehicle_routes(0x18F0090C, True) == []       # VDC2 from another source address
    assert j1939.vehicle_routes(0x0F0090B, False) == []       # an 11-bit frame is not J1939
    ccvs = bytes([0, 0x00, 0x28, 0, 0, 0, 0, 0])               # SPN 84 raw 0x2800 = 10240 / 256 = 40 km/h
    (speed,) = j1939.vehicle_routes(0x18FEF117, True)
    assert speed.decode_data(ccvs, 0.0, NAN)[0]["VehicleSpeed"] == pytest.approx(40 / 3.6)
    with pytest.raises(Rejected):                              # 0xFFFF: not available
        speed.decode_data(bytes([0, 0xFF, 0xFF, 0, 0, 0, 0, 0]), 0.1, NAN)


def test_j1939_kernel_filters_mask_priority_out(j1939) -> None:
    filters = {(f.can_id, f.can_mask, f.extended) for f in j1939.kernel_filters()}
    assert (0xF0090B, 0x3FFFF00 | 0xFF, True) in filters       # VDC2 from 0x0B, any priority
    assert (0xFEF100, 0x3FFFF00, True) in filters              # CCVS1 from anyone
    for can_id, mask, _ in filters - {(f.can_id, f.can_mask, False) for f in j1939.kernel_filters()}:
        if can_id == 0xF0090B:
            assert (0x0CF0090B & mask) == (can_id & mask) and (0x18F0090C & mask) != (can_id & mask)


def test_toyota_speed_with_toyotas_checksum() -> None:
    from opendbc.can import CANPacker

    imap = wiring(load_settings(ROOT / "config" / "vehicles" / "toyota_tss.toml")).input_map
    data = bytes(CANPacker("toyota_nodsu_pt_generated").pack(0xB4, {"SPEED": 72.0}))
    # SPEED 47|16 big-endian (0.01 km/h): bytes 5-6 = 7200 = 0x1C20; CHECKSUM byte 7 = Toyota's
    # sum of the ID's bytes (0x00 + 0xB4), the length (8) and bytes 0-6, mod 256
    assert data[5:7] == bytes([0x1C, 0x20])
    assert data[7] == (0xB4 + 8 + sum(data[:7])) & 0xFF
    (speed,) = imap.vehicle_routes(0xB4, False)
    assert speed.decode_data(data, 0.0, NAN)[0]["VehicleSpeed"] == pytest.approx(20.0)
    with pytest.raises(Rejected) as info:
        speed.decode_data(data[:7] + bytes([data[7] ^ 0x10]), 0.01, NAN)
    assert info.value.counter == CHECKSUM
