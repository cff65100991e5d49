"""The monitor decodes the J1939 and CANopen profile frames (bytes from the profile tests' tables)."""

import can

from tiltcan.monitor.stats import BusStats


def msg(cid, data, ext):
    return can.Message(timestamp=1.0, arbitration_id=cid, is_extended_id=ext, data=bytes.fromhex(data))


def test_profile_frames_are_decoded_not_unknown():
    stats = BusStats()
    for cid, data, ext in [(0x0CF029E3, "ffffff00007d1f04", True), (0x18FECAE3, "04ff01f0e901ffff", True),
                           (0x18EEFFFE, "0000000000000080", True), (0x70A, "05", False),
                           (0x18A, "f401", False), (0x08A, "0010010200000000", False)]:
        stats.feed(msg(cid, data, ext), 1.0)
    snap = stats.snapshot(1.0)
    assert snap.unknown_frames == 0
    text = " ".join(snap.profiles)
    assert "J1939[E3] SSI2 roll=0.0 " in text and "FOM=FullyFunctional/NotAvailable" in text
    assert "DM1=SPN 520193 FMI 9" in text and "cannot-claim NAME 8000000000000000" in text
    assert "CANopen[10] OPERATIONAL TPDO1=500 EMCY=0x1000" in text


def test_other_extended_frames_stay_unknown():
    stats = BusStats()
    stats.feed(msg(0x18FEEE00, "0011223344556677", True), 1.0)
    assert stats.snapshot(1.0).unknown_frames == 1
