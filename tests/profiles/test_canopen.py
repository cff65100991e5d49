"""The CiA 410 device against CiA 301 bytes worked out by hand (SDO, NMT, TPDO, EMCY, store)."""

import math
import struct

import can
import pytest

pytest.importorskip("canopen")

from tiltcan.profiles.canopen.device import CANopenDevice  # noqa: E402
from tiltcan.profiles.settings import CANopenSettings  # noqa: E402
from tiltcan.profiles.view import MountControl, TiltView  # noqa: E402


class Mount:
    def __init__(self, offset=0.0):
        self.offset = offset

    def control(self):
        return MountControl(lambda: self.offset, self.set)

    def set(self, x):
        self.offset = x


def device(tmp_path=None, **kw):
    m = Mount()
    d = CANopenDevice(CANopenSettings(enabled=True, **kw), "roll", m.control(),
                      None if tmp_path is None else tmp_path / "can0.canopen.toml")
    return d, m


def view(t, raw_angle, m, status=0):
    """The TiltAngle the pipeline would send: the raw estimate less the mounting offset."""
    return TiltView(t, raw_angle - m.offset if status < 2 else math.nan, 0.0, status)


def rx(d, cid, data, t=0.0):
    d.on_frame(can.Message(timestamp=t, arbitration_id=cid, is_extended_id=False, data=bytes(data)))
    return [(c, x.hex()) for _, c, x in d.take()]


def sdo_read(d, index, sub=0):
    return rx(d, 0x60A, struct.pack("<BHB4x", 0x40, index, sub))


def test_boot_up_then_heartbeat_at_0x1017():
    d, m = device(heartbeat_ms=100)
    d.poll(view(0.0, 1.0, m))
    assert [(c, x.hex()) for _, c, x in d.take()] == [(0x70A, "00")]  # boot-up
    beats = []
    for k in range(1, 31):
        d.poll(view(0.01 * k, 1.0, m))
        beats += [(round(t, 3), x.hex()) for t, c, x in d.take() if c == 0x70A]
    assert beats == [(0.1, "7f"), (0.2, "7f"), (0.3, "7f")]  # pre-operational, every 100 ms


def test_sdo_reads_device_type_and_slope():
    d, m = device()
    d.poll(view(0.0, 12.345, m))
    d.take()
    assert sdo_read(d, 0x1000) == [(0x58A, "43001000" + "9a010100")]  # profile 410 = 0x019A
    assert sdo_read(d, 0x6010) == [(0x58A, "4b106000" + "d2040000")]  # 1234 x 0.01 deg
    assert sdo_read(d, 0x6000) == [(0x58A, "4b006000" + "0a000000")]


@pytest.mark.parametrize("request_hex, abort", [
    ("40002000" + "00000000", "80002000" + "00000206"),  # unknown object: 0x06020000
    ("40106009" + "00000000", "80106009" + "11000906"),  # 0x6010 has no sub-index 9: 0x06090011
    ("401060", "80106000" + "01000405"),  # 3 bytes: command not valid, 0x05040001
    ("e0106000" + "00000000", "80106000" + "01000405"),  # no such command specifier
    ("21126000" + "64000000", "80126000" + "12000706"),  # 100 bytes into 16-bit 0x6012: 0x06070012
    ("2b106000" + "01000000", "80106000" + "02000106"),  # 0x6010 is read-only: 0x06010002
])
def test_bad_sdo_requests_get_the_abort_code(request_hex, abort):
    d, m = device()
    d.poll(view(0.0, 1.0, m))
    d.take()
    assert rx(d, 0x60A, bytes.fromhex(request_hex)) == [(0x58A, abort)]


def test_oversized_segments_abort():
    d, m = device()
    d.poll(view(0.0, 1.0, m))
    d.take()
    # a segmented download to 0x1008's string without a size, then ten full segments
    assert rx(d, 0x60A, bytes.fromhex("20081000" + "00000000")) == [(0x58A, "60081000" + "00000000")]
    got = []
    for k in range(12):
        got += rx(d, 0x60A, bytes(((k & 1) << 4,)) + b"x" * 7)
    assert got[:9] == [(0x58A, ("20" if k & 1 else "30") + "00" * 7) for k in range(1, 10)]  # 63 bytes taken
    assert got[9] == (0x58A, "80081000" + "12000706")  # the 10th segment is over 64 bytes: 0x06070012
    assert got[10] == (0x58A, "80000000" + "01000405")  # no transfer any more: command not valid


def test_nmt_starts_and_stops_tpdo1_at_the_event_timer():
    d, m = device(event_timer_ms=20)
    d.poll(view(0.0, 5.0, m))
    d.take()
    sent = []
    rx(d, 0x000, b"\x01\x0a", 0.005)  # start node 10
    for k in range(1, 11):
        d.poll(view(0.01 * k, 5.0, m))
        sent += [(round(t, 3), x.hex()) for t, c, x in d.take() if c == 0x18A]
    # 500 = 5.00 deg, every 20 ms on the output grid from boot-up (the first expiry after the start)
    assert sent == [(0.02, "f401"), (0.04, "f401"), (0.06, "f401"), (0.08, "f401"), (0.1, "f401")]
    rx(d, 0x000, b"\x02\x00", 0.1)  # stop all
    for k in range(11, 20):
        d.poll(view(0.01 * k, 5.0, m))
        assert [c for _, c, _ in d.take() if c == 0x18A] == []
    assert sdo_read(d, 0x1000) == []  # no SDO while stopped


def test_tpdo_on_sync():
    d, m = device(event_timer_ms=0)
    d.poll(view(0.0, -1.5, m))
    rx(d, 0x000, b"\x01\x0a")
    assert rx(d, 0x60A, bytes.fromhex("2f001802" + "01000000")) == [(0x58A, "60001802" + "00000000")]
    assert rx(d, 0x080, b"", 0.01) == [(0x18A, "6aff")]  # -150 x 0.01 deg


def test_preset_is_the_mounting_zero_and_is_stored(tmp_path):
    d, m = device(tmp_path)
    d.poll(view(0.0, 3.0, m))
    d.take()
    # preset 0x6012 = 500 (5.00 deg): TiltAngle reads 5.00 from now on
    assert rx(d, 0x60A, bytes.fromhex("2b126000" + "f4010000")) == [(0x58A, "60126000" + "00000000")]
    assert m.offset == pytest.approx(-2.0)
    d.poll(view(0.01, 3.0, m))
    assert sdo_read(d, 0x6010)[0][1].endswith("f4010000") and sdo_read(d, 0x6013)[0][1].endswith("c8000000")
    assert rx(d, 0x60A, bytes.fromhex("23101001") + b"save") == [(0x58A, "60101001" + "00000000")]
    text = (tmp_path / "can0.canopen.toml").read_text()
    assert "mount_offset = -2.0" in text
    d2, m2 = device(tmp_path)  # a restart
    assert m2.offset == pytest.approx(-2.0)
    assert rx(d2, 0x60A, bytes.fromhex("23111001") + b"load") == [(0x58A, "60111001" + "00000000")]
    assert not (tmp_path / "can0.canopen.toml").exists()
    assert rx(d2, 0x60A, bytes.fromhex("23101001") + b"nope") == [(0x58A, "80101001" + "20000008")]


def test_store_refused_without_a_place():
    d, m = device()
    d.poll(view(0.0, 3.0, m))
    d.take()
    assert rx(d, 0x60A, bytes.fromhex("23101001") + b"save") == [(0x58A, "80101001" + "20000008")]


def test_emcy_and_error_register_follow_the_status():
    d, m = device()
    d.poll(view(0.0, 3.0, m))
    d.take()
    d.poll(TiltView(0.01, math.nan, math.nan, 2, frozenset({"gyro"})))
    assert [(c, x.hex()) for _, c, x in d.take() if c == 0x8A] == [(0x8A, "0010010200000000")]
    assert sdo_read(d, 0x1001) == [(0x58A, "4f011000" + "01000000")]
    assert sdo_read(d, 0x6010)[0][1] == "80106000" + "22000008"  # no valid slope: device state
    d.poll(view(0.02, 3.0, m))
    assert [(c, x.hex()) for _, c, x in d.take() if c == 0x8A] == [(0x8A, "0000000000000000")]
