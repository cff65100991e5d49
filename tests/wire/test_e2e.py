"""E2E Profile 1 against the spec's test vectors (known bytes) and its CRC definition."""

import pytest

from tiltcan.wire import e2e
from tiltcan.wire.e2e import CounterTracker, CounterVerdict

# shared/spec/can-interface.md, "Test vectors": (ID, bytes 1..7, full frame after protection)
SPEC_VECTORS = [
    (0x100, "03 11 22 33 44 55 66", "A9 03 11 22 33 44 55 66"),
    (0x123, "0E 00 FF 7F 00 00 80", "97 0E 00 FF 7F 00 00 80"),
    (0x7FF, "00 00 00 00 00 00 00", "03 00 00 00 00 00 00 00"),
]


def reference_crc(can_id: int, payload: bytes) -> int:
    """CRC-8 SAE J1850 as the spec words it, bit by bit: poly 0x1D, start 0, no XOR."""
    crc = 0x00
    for byte in bytes([can_id & 0xFF, (can_id >> 8) & 0xFF]) + payload:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


@pytest.mark.parametrize("can_id, payload, frame", SPEC_VECTORS)
def test_protect_matches_spec_vectors(can_id, payload, frame):
    data = bytearray([0]) + bytearray.fromhex(payload)
    e2e.protect(can_id, data)
    assert data == bytearray.fromhex(frame)


@pytest.mark.parametrize("can_id, payload, frame", SPEC_VECTORS)
def test_reference_crc_matches_spec_vectors(can_id, payload, frame):
    assert reference_crc(can_id, bytes.fromhex(payload)) == bytes.fromhex(frame)[0]


@pytest.mark.parametrize("can_id, payload, frame", SPEC_VECTORS)
def test_crc_ok_accepts_vectors_and_rejects_any_single_bit_flip(can_id, payload, frame):
    data = bytes.fromhex(frame)
    assert e2e.crc_ok(can_id, data)
    for bit in range(64):
        flipped = bytearray(data)
        flipped[bit // 8] ^= 1 << (bit % 8)
        assert not e2e.crc_ok(can_id, bytes(flipped)), f"bit {bit} flip accepted"
    assert not e2e.crc_ok(can_id ^ 0x001, data), "another data ID accepted"


def test_counter_runs_0_to_14_then_wraps_to_0():
    seq, c = [], 14
    for _ in range(17):
        c = e2e.next_counter(c)
        seq.append(c)
    assert seq == list(range(15)) + [0, 1]
    assert 15 not in seq


def test_tracker_verdicts():
    t = CounterTracker()
    assert t.update(13).verdict is CounterVerdict.OK  # first frame
    assert t.update(14).verdict is CounterVerdict.OK
    assert t.update(0).verdict is CounterVerdict.OK  # wrap 14 -> 0 is +1
    assert t.update(0).verdict is CounterVerdict.REPEATED
    jump = t.update(4)
    assert jump.verdict is CounterVerdict.JUMP and jump.lost == 3
    assert t.update(15).verdict is CounterVerdict.INVALID


def test_tracker_counts_whole_laps_from_elapsed_time():
    t = CounterTracker()
    t.update(2)
    # 2 -> 5 after 33 periods: 3 counter steps + 2 laps of 15 = 33 frames, 32 lost
    result = t.update(5, frames_elapsed=33.0)
    assert result.verdict is CounterVerdict.JUMP and result.lost == 32
    # the same counter after exactly one lap is not a repeat but 14 lost frames
    t.update(7)
    result = t.update(7, frames_elapsed=15.0)
    assert result.verdict is CounterVerdict.JUMP and result.lost == 14


def test_crc_ok_agrees_with_the_reference_on_random_frames_and_any_counter():
    import random

    rng = random.Random(5)
    for _ in range(3000):
        can_id = rng.randrange(0x800)
        body = bytes(rng.randrange(256) for _ in range(7))  # counter nibble 0..15, 15 included
        good = bytes([reference_crc(can_id, body)]) + body
        wrong = bytes([good[0] ^ (1 + rng.randrange(255))]) + body
        for kind in (bytes, bytearray):
            assert e2e.crc_ok(can_id, kind(good)) and not e2e.crc_ok(can_id, kind(wrong))
