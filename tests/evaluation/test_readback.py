"""evaluate's numpy read-back of outputs and PotAngle (offline/readback.py) against the
codec's frame-by-frame decode: the same series, the same E2E count, on logs with bad frames."""

from __future__ import annotations

import random
from pathlib import Path

import can
import numpy as np
import pytest

from tiltcan.config import load_settings
from tiltcan.evaluation import ANGLE_SIGNALS, decode_outputs, pot_reference
from tiltcan.logs import FrameWriter, process_log, read_frames
from tiltcan.offline.readback import output_series, pot_series
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames
from tiltcan.wire import Codec
from tiltcan.wire.e2e import protect
from tiltcan.wire.table import load_table


def _write(frames: list[can.Message], path: Path) -> Path:
    with FrameWriter(path) as w:
        for f in frames:
            w.write(f)
    return path


def _spoiled(frames: list[can.Message], ids: set[int], seed: int) -> list[can.Message]:
    """Bad CRCs, short frames, error and remote frames and extended twins on ``ids``."""
    rng = random.Random(seed)
    out = []
    for f in frames:
        data = bytearray(f.data)
        r = rng.random()
        if f.arbitration_id in ids and r < 0.03:
            data[0] ^= 0x21  # bad CRC
        elif f.arbitration_id in ids and r < 0.04:
            data = data[:5]  # wrong length
        elif f.arbitration_id in ids and r < 0.045:
            out.append(can.Message(timestamp=f.timestamp, arbitration_id=f.arbitration_id, is_remote_frame=True))
        elif f.arbitration_id in ids and r < 0.05:
            out.append(can.Message(timestamp=f.timestamp, arbitration_id=f.arbitration_id, is_extended_id=True,
                                   data=data))
        out.append(can.Message(timestamp=f.timestamp, arbitration_id=f.arbitration_id, data=data,
                               is_extended_id=f.is_extended_id))
    return out


def _same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        assert np.array_equal(a[k].t, b[k].t), k
        assert np.array_equal(a[k].value, b[k].value, equal_nan=True), k


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_outputs_read_back_as_the_codec_decodes_them(suffix: str, tmp_path: Path) -> None:
    src = _write(list(iter_frames(simulate("faults", seconds=6.0, seed=3))), tmp_path / "in.log")
    out = tmp_path / "out.log"
    process_log(src, out, load_settings())
    codec = Codec()
    outputs = [m for m in codec.db.messages if m.senders and m.senders[0] == "TILTCAN"]
    spoiled = _write(_spoiled(list(read_frames(out)), {m.frame_id for m in outputs}, 4), tmp_path / f"bad{suffix}")
    table = load_table()
    specs = [table.message(m.name) for m in outputs]
    for wanted in (frozenset(ANGLE_SIGNALS), None):
        got = output_series(spoiled, specs, wanted)
        assert got is not None
        ref = decode_outputs(read_frames(spoiled), codec, wanted)
        _same(got[0], ref[0])
        assert got[1] == ref[1] > 50
    assert np.isnan(got[0]["TiltAngle"].value).any()  # SNA while INIT/INVALID read back as nan


def test_pot_angle_read_back_as_the_codec_decodes_it(tmp_path: Path) -> None:
    frames = list(iter_frames(simulate("calibration", seconds=8.0, seed=2)))
    pot = load_table().message("PotAngle")
    rng = random.Random(5)
    for f in frames:
        if f.arbitration_id == pot.frame_id and rng.random() < 0.05:
            f.data = bytearray(f.data)
            f.data[2:4] = b"\xff\x7f"  # out of range (or SNA), with a good CRC: the value check refuses it
            protect(f.arbitration_id, f.data)
    log = _write(_spoiled(frames, {pot.frame_id}, 6), tmp_path / "in.log")
    got, ref = pot_series(log, pot), pot_reference(read_frames(log))
    assert got.t.size == ref.t.size > 500
    assert ref.t.size < sum(f.arbitration_id == pot.frame_id for f in frames) * 0.98  # some were refused
    assert np.array_equal(got.t, ref.t) and np.array_equal(got.value, ref.value)
