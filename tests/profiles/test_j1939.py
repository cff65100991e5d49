"""The J1939 node against bytes worked out by hand from J1939-21/-71/-73/-81 (no stack, no kernel)."""

import math

import can
import pytest

from tiltcan.profiles.j1939 import pgns
from tiltcan.profiles.j1939.ids import Name
from tiltcan.profiles.j1939.node import J1939Node
from tiltcan.profiles.settings import J1939Settings
from tiltcan.profiles.view import TiltView

OK, DEGRADED, INVALID = 0, 1, 2


def view(t, angle=0.0, status=OK, missing=frozenset(), latency=0.002, rate=0.0):
    return TiltView(t, angle if status in (OK, DEGRADED) else math.nan, rate, status, frozenset(missing), latency)


def frame(cid, data, t=0.0):
    return can.Message(timestamp=t, arbitration_id=cid, is_extended_id=True, data=bytes(data))


def claimed(node, t0=0.0):
    """Start the node and run it past the 250 ms claim wait; returns the frames sent."""
    out = []
    for k in range(30):
        out += node.poll(view(t0 + 0.01 * k))
    return out


# every NAME field 1 (function 0x82): each bit placed by hand from J1939-81's layout
def test_name_bytes():
    n = Name(1, 1, 1, 1, 0x82, 1, 1, 1, True)
    assert n.to_bytes() == bytes.fromhex("0100200009820291")


@pytest.mark.parametrize("roll, fom, latency, expected", [
    (0.0, pgns.FOM_OK, 0.002, "ffffff00007d1f04"),  # (0 + 250) * 32768 = 0x7D0000
    (-10.0, pgns.FOM_DEGRADED, 0.0, "ffffff0000785f00"),  # 240 * 32768 = 0x780000, roll FOM 1
    (math.nan, pgns.FOM_NA, 0.0005, "ffffffffffffff01"),  # not available: all ones, FOM 3
])
def test_ssi2_bytes(roll, fom, latency, expected):
    assert pgns.ssi2(math.nan, roll, pgns.FOM_NA, fom, latency).hex() == expected


def test_dm1_bytes():
    assert pgns.dm1([]).hex() == "00ff00000000ffff"
    # SPN 520193 = 0x7F001, FMI 9, 1 occurrence; amber lamp on
    assert pgns.dm1([pgns.dtc(520193, 9, 1)]).hex() == "04ff01f0e901ffff"


def test_claim_then_ssi2_every_10ms_at_priority_3():
    node = J1939Node(J1939Settings(enabled=True), "roll")
    out = claimed(node)
    assert (out[0].arbitration_id, out[0].data) == (0x18EEFFE2, Name().to_bytes())
    ssi2 = [f for f in out if f.arbitration_id == 0x0CF029E2]
    assert ssi2[0].t == pytest.approx(0.25)  # nothing but the claim for 250 ms (J1939-81)
    assert [round(b.t - a.t, 6) for a, b in zip(ssi2, ssi2[1:])] == [0.01] * (len(ssi2) - 1)
    assert ssi2[0].data.hex() == "ffffff00007d1f04"


def test_pitch_axis_and_invalid():
    node = J1939Node(J1939Settings(enabled=True), "pitch")
    claimed(node)
    f = [x for x in node.poll(view(0.3, angle=2.0)) if x.arbitration_id == 0x0CF029E2][0]
    assert f.data[:3] == round(252 * 32768).to_bytes(3, "little") and f.data[6] == 0xF1
    f = [x for x in node.poll(view(0.31, status=INVALID, missing={"gyro"})) if x.arbitration_id == 0x0CF029E2][0]
    assert f.data.hex() == "ffffffffffffff04"


def test_timeout_in_dm1_at_once():
    node = J1939Node(J1939Settings(enabled=True), "roll")
    claimed(node)
    out = node.poll(view(0.5, status=INVALID, missing={"gyro"}))
    dm1 = [f for f in out if f.arbitration_id == 0x18FECAE2]
    assert dm1 and dm1[0].data.hex() == "04ff01f0e901ffff"


def test_two_faults_go_by_bam():
    node = J1939Node(J1939Settings(enabled=True), "roll")
    claimed(node)
    out = node.poll(view(0.5, status=INVALID, missing={"gyro", "pendulum"}))
    cm = [f for f in out if f.arbitration_id == 0x1CECFFE2]
    assert cm[0].data.hex() == "200a0002ffcafe00"  # BAM, 10 bytes, 2 packets, PGN 65226
    dts = []
    for k in range(1, 12):
        dts += [f for f in node.poll(view(0.5 + 0.01 * k, status=INVALID, missing={"gyro", "pendulum"}))
                if f.arbitration_id == 0x1CEBFFE2]
    assert [d.data[0] for d in dts] == [1, 2] and round(dts[1].t - dts[0].t, 3) == 0.05
    assert (dts[0].data + dts[1].data[1:]).hex().startswith("01" + "04ff" + "00f0e901" + "01f0e901")  # pendulum, gyro DTCs


def test_requests():
    node = J1939Node(J1939Settings(enabled=True), "roll")
    claimed(node)
    node.poll(view(0.3))
    req = lambda da, pgn: frame(0x18EA0000 | da << 8 | 0x21, pgn.to_bytes(3, "little"), 0.305)
    ans = node.on_frame(req(0xE2, 61481))
    assert [f.arbitration_id for f in ans] == [0x0CF029E2]
    ans = node.on_frame(req(0xFF, 60928))
    assert [(f.arbitration_id, bytes(f.data)) for f in ans] == [(0x18EEFFE2, Name().to_bytes())]
    # unknown PGN to us: NACK to global, requester 0x21 in byte 5 (J1939-21); to global: silence
    ans = node.on_frame(req(0xE2, 65262))
    assert [(f.arbitration_id, f.data.hex()) for f in ans] == [(0x18E8FFE2, "01ffffff21eefe00")]
    assert node.on_frame(req(0xFF, 65262)) == []
    assert node.on_frame(req(0x30, 61481)) == []  # to another node
    assert node.on_frame(frame(0x18EAE221, b"\x29")) == []  # malformed: ignored


def contend(node, name_int, t=0.4):
    return node.on_frame(frame(0x18EEFFE2, name_int.to_bytes(8, "little"), t))


def test_lower_priority_contender_gets_our_claim_again():
    node = J1939Node(J1939Settings(enabled=True, identity_number=5), "roll")
    claimed(node)
    ans = contend(node, int(Name(identity_number=6)))
    assert [f.arbitration_id for f in ans] == [0x18EEFFE2] and node.address == 0xE2


def test_higher_priority_contender_next_address():
    node = J1939Node(J1939Settings(enabled=True, identity_number=5), "roll")
    claimed(node)
    ans = contend(node, int(Name(identity_number=4)))
    assert [f.arbitration_id for f in ans] == [0x18EEFFE3] and node.address == 0xE3
    out = []
    for k in range(1, 30):
        out += node.poll(view(0.4 + 0.01 * k))
    ids = {f.arbitration_id for f in out}
    assert 0x0CF029E2 not in ids and 0x0CF029E3 in ids  # never from the lost address
    assert min(f.t for f in out if f.arbitration_id == 0x0CF029E3) >= 0.4 + 0.25 - 1e-9


def test_higher_priority_contender_silent():
    node = J1939Node(J1939Settings(enabled=True, identity_number=5, on_lost="silent"), "roll")
    claimed(node)
    ans = contend(node, int(Name(identity_number=4)))
    assert [f.arbitration_id for f in ans] == [0x18EEFFFE]  # Cannot Claim, from the null address
    out = []
    for k in range(1, 100):
        out += node.poll(view(0.4 + 0.01 * k))
    assert out == [] and node.address is None and node.suppressed > 90
    req = frame(0x18EAFF21, (60928).to_bytes(3, "little"), 1.5)
    assert [f.arbitration_id for f in node.on_frame(req)] == [0x18EEFFFE]
    assert "cannot claim" in node.claimer.events[-1]
