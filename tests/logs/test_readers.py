"""The numpy log readers against python-can's (the streaming path's) on the same files."""

from __future__ import annotations

import random

import numpy as np
import pytest

from tiltcan.logs import FrameWriter, read_frames
from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.readers import parse_candump, read_arrays
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames


def test_candump_timestamps_are_the_doubles_float_gives():
    rng = random.Random(7)
    texts = [f"{rng.uniform(0, 2e6):f}" for _ in range(50_000)] + ["0.000000", "9999999.999999", "1.000001"]
    fa = parse_candump("".join(f"({t}) vcan0 100#00\n" for t in texts).encode())
    assert fa is not None
    assert np.array_equal(fa.t, np.array([float(t) for t in texts]))


def test_mixed_decimals_still_exact():
    texts = ["1.5", "2.25", "3.125000", "10.0"]
    fa = parse_candump("".join(f"({t}) can1 7FF#0102 T\n" for t in texts).encode())
    assert fa is not None and list(fa.t) == [float(t) for t in texts]
    assert fa.first_channel == "can1" and fa.fid.tolist() == [0x7FF] * 4 and fa.nbytes.tolist() == [2] * 4


@pytest.mark.parametrize("line", ["(1.0) vcan0 101#R", "(1.0) vcan0 20000080#0000000000000000",
                                  "(1.0) vcan0 101##1AABB", "(1.0)  vcan0 101#00", "(1e3) vcan0 101#00",
                                  "(1.0) vcan0 1ABCDEF0#00", "(1.0) vcan0 101#0011\r", "   ", "garbage"])
def test_odd_lines_read_as_python_can_reads_them(line):
    import io

    from can.io.canutils import CanutilsLogReader

    text = f"(0.5) vcan0 100#00\n(0.6) vcan0 101#0102 R\n{line}\n(2.0) vcan0 102#03\n"
    try:
        ref = FrameArrays.from_messages(list(CanutilsLogReader(io.StringIO(text))))
    except Exception:  # python-can refuses the file: the numpy reader must hand it over whole
        assert parse_candump(text.encode()) is None
        return
    got = parse_candump(text.encode())
    assert got is not None
    for name in ("t", "fid", "ext", "err", "rtr", "nbytes", "data"):
        assert np.array_equal(getattr(got, name), getattr(ref, name)), name
    assert got.first_channel == ref.first_channel


@pytest.mark.parametrize("suffix", [".log", ".blf", ".csv"])
def test_same_frames_as_python_can(tmp_path, suffix):
    path = tmp_path / f"x{suffix}"
    with FrameWriter(path) as w:
        for f in iter_frames(simulate("faults", seconds=3.0, seed=9)):
            w.write(f)
    a, b = read_arrays(path), FrameArrays.from_messages(read_frames(path))
    for name in ("t", "fid", "ext", "err", "rtr", "nbytes", "data"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.first_channel == b.first_channel


def test_csv_timestamps_of_any_length_are_float_of_the_text(tmp_path):
    from tiltcan.offline.readers import parse_csv

    rng = random.Random(5)
    stamps = [repr(rng.uniform(0, 3e3)) for _ in range(20_000)] + ["0.5", "12", "1e-05"]
    rows = "".join(f"{t},0x100,0,0,0,8,AAAAAAAAAAA=\n" for t in stamps)
    fa = parse_csv(b"timestamp,arbitration_id,extended,remote,error,dlc,data\n" + rows.encode())
    assert fa is not None and np.array_equal(fa.t, np.array([float(t) for t in stamps]))
