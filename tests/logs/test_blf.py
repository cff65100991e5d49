"""tiltcan's BLF reader and writer (no python-can) against python-can's BLFReader/BLFWriter."""

from __future__ import annotations

import random

import can
import numpy as np
import pytest

from tiltcan.offline.blf import blf_bytes, read_blf
from tiltcan.offline.frames import FrameArrays


def _frames(rng: random.Random, n: int, t0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = t0 + np.cumsum([rng.uniform(0.0, 0.003) for _ in range(n)])
    fid = np.array([rng.choice([0x200, 0x210, 0x7FF, 0x0]) for _ in range(n)], dtype=np.int64)
    data = np.frombuffer(rng.randbytes(8 * n), dtype=np.uint8).reshape(n, 8).copy()
    return t, fid, data


def _python_can(path, t, fid, data, channel) -> bytes:
    writer = can.BLFWriter(str(path))
    for i in range(t.size):
        msg = can.Message(timestamp=float(t[i]), arbitration_id=int(fid[i]), is_extended_id=False, dlc=8,
                          data=bytearray(data[i].tobytes()))
        if channel is not None:
            msg.channel = channel
        writer.on_message_received(msg)
    writer.stop()
    return path.read_bytes()


@pytest.mark.parametrize("n, t0, channel", [
    (0, 0.0, None), (1, 0.0, "vcan0"), (2730, 0.0001, None), (2731, 12.3456789, "can3"),
    (6000, 1_765_000_000.123456, 0), (9300, 1_700_000_000.9999, "vcan"), (500, 5.0, 7),
])
def test_writer_makes_python_cans_bytes(tmp_path, n, t0, channel):
    """Across container boundaries (2731 objects fill 128 KiB), wall-clock and small stamps,
    channels by number, by name and none."""
    t, fid, data = _frames(random.Random(n), n, t0)
    assert blf_bytes(t, fid, data, channel) == _python_can(tmp_path / "ref.blf", t, fid, data, channel)


@pytest.mark.parametrize("t0", [0.0, 1_765_000_000.5])
def test_reader_reads_what_python_can_reads(tmp_path, t0):
    t, fid, data = _frames(random.Random(2), 7000, t0)
    path = tmp_path / "x.blf"
    _python_can(path, t, fid, data, "can2")
    ours = read_blf(path)
    ref = FrameArrays.from_messages(can.BLFReader(str(path)))
    assert ours is not None
    for name in ("t", "fid", "ext", "err", "rtr", "nbytes", "data"):
        assert np.array_equal(getattr(ours, name), getattr(ref, name)), name
    assert ours.first_channel == ref.first_channel == 2


@pytest.mark.parametrize("damage", ["signature", "truncated", "header_size"])
def test_reader_hands_damaged_files_to_python_can(tmp_path, damage):
    t, fid, data = _frames(random.Random(3), 100, 0.0)
    raw = bytearray(blf_bytes(t, fid, data, None))
    if damage == "signature":
        raw[:4] = b"XXXX"
    elif damage == "truncated":
        raw = raw[: len(raw) - 10]
    else:
        raw[4:8] = (10).to_bytes(4, "little")
    path = tmp_path / "bad.blf"
    path.write_bytes(bytes(raw))
    assert read_blf(path) is None
