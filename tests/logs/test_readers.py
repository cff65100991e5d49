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


def _python_can(text: str) -> FrameArrays | None:
    import io

    from can.io.canutils import CanutilsLogReader

    try:
        return FrameArrays.from_messages(list(CanutilsLogReader(io.StringIO(text))))
    except Exception:
        return None


def _odd_line(rng: random.Random, t: float) -> str:
    return rng.choice([
        f"({t:f}) vcan0 101#R", f"({t:f}) vcan0 20000080#0011", f"({t:f}) vcan0 1ABCDEF0#00 R",
        f"({t:f})  vcan0 101#00", f"({t:f}) vcan0 101#0011\r", f"({t:f}) vcan0 101#00112 R",
        f"({t:f}) can0 1#00", f"({t:.3f}) vcan1 102#0A0B", f"({t:f}) vcan0 101#001122 R",
        f"({t:f}) v#n0 101#00", "", "  ",
    ])


@pytest.mark.parametrize("seed, refused", [(0, False), (1, False), (2, False), (3, False), (4, False),
                                           (5, "101#0G"), (6, "101#00 X")])
def test_fixed_width_runs_with_odd_lines_inside_read_as_python_can_reads_them(seed, refused):
    """Runs of equal-length lines (the fast tier) broken by every kind of odd line python-can
    reads, or by one it refuses (then python-can must read the file: the same error)."""
    rng = random.Random(seed)
    lines, t = [], rng.choice([0.0, 9.9, 1.7e9])
    channel = rng.choice(["vcan0", "can1", "0", "slcan_x"])
    for _ in range(rng.randrange(200, 3000)):
        t += rng.uniform(0.0, 0.004)
        if rng.random() < 0.01:
            lines.append(_odd_line(rng, t))
            continue
        data = bytes(rng.randrange(256) for _ in range(rng.choice([8, 8, 8, 2, 0])))
        hexes = data.hex() if rng.random() < 0.05 else data.hex().upper()
        flag = rng.choice(["", " R", " R", " T", " r"]) if rng.random() < 0.1 else " R"
        lines.append(f"({t:f}) {channel} {rng.choice([0x100, 0x101, 0x102, 0x7FF, 0x0A]):03X}#{hexes}{flag}")
    if refused:
        lines.insert(len(lines) // 2, f"({t:f}) vcan0 {refused}")
    text = "\n".join(lines) + rng.choice(["\n", ""])
    ref = _python_can(text)
    assert (ref is None) == bool(refused)
    got = parse_candump(text.encode())
    if ref is None:  # python-can refuses the file: the numpy reader must hand it over whole
        assert got is None
        return
    assert got is not None
    for name in ("t", "fid", "ext", "err", "rtr", "nbytes", "data"):
        assert np.array_equal(getattr(got, name), getattr(ref, name)), name
    assert got.first_channel == ref.first_channel


def test_fixed_width_tier_takes_the_canonical_runs(monkeypatch):
    """The fast tier really is what reads a recorder's file (else the test above proves little)."""
    from tiltcan.offline import candump, candump_lines

    calls = []
    real = candump_lines.general_lines
    monkeypatch.setattr(candump_lines, "general_lines", lambda *a: calls.append(a[2].size) or real(*a))
    text = "".join(f"({10 + k * 0.001:f}) vcan0 101#0011223344556677 R\n" for k in range(5000))
    fa = candump.parse_candump(text.encode())
    assert fa is not None and len(fa) == 5000 and calls == []
    text = text.replace("(10.500000) vcan0 101#0011223344556677 R", "(10.500000) vcan0 101#R")
    fa = candump.parse_candump(text.encode())
    assert calls == [1] and len(fa) == 5000 and np.flatnonzero(fa.rtr).tolist() == [500]


@pytest.mark.parametrize("seed, pos, char", [(s, None, None) for s in range(40)] +
                         [(40, 13, " "), (41, 14, "#"), (42, 15, ")"), (43, 3, "."), (44, 1, " ")])
def test_one_corrupt_character_inside_a_fixed_width_run(seed, pos, char):
    """A line of the run's width with one character changed (at random, or in the channel
    name and the timestamp): read as python-can reads it, or handed over whole when
    python-can refuses it."""
    rng = random.Random(100 + seed)
    lines = [f"({12.5 + k * 0.001:f}) vcan0 {0x100 + k % 3:03X}#{rng.randbytes(8).hex().upper()} R" for k in range(300)]
    k = rng.randrange(len(lines))
    pos = rng.randrange(len(lines[k])) if pos is None else pos
    char = rng.choice("0123456789ABCDEFabcdefxX.()# #R\r") if char is None else char
    lines[k] = lines[k][:pos] + char + lines[k][pos + 1:]
    text = "\n".join(lines) + "\n"
    ref, got = _python_can(text), parse_candump(text.encode())
    if ref is None:
        assert got is None
        return
    assert got is not None
    for name in ("t", "fid", "ext", "err", "rtr", "nbytes", "data"):
        assert np.array_equal(getattr(got, name), getattr(ref, name)), (name, lines[k])
    assert got.first_channel == ref.first_channel
