"""The chunked engine (issue 21): the same bytes as the whole-log run and ``--engine stream``,
whatever the chunk size and wherever a boundary falls, and each piece of state it carries
across a boundary shown to matter (dropping it changes the output)."""

from __future__ import annotations

import random
from pathlib import Path

import can
import numpy as np
import pytest

from tests.logs.test_batch_equivalence import _mangled, _write
from tiltcan.cli import main
from tiltcan.config import load_settings
from tiltcan.estimation import EstimatorBank
from tiltcan.logs import process_log
from tiltcan.logs.formats import read_frames
from tiltcan.offline import chunked
from tiltcan.offline.chunked import cut, process_log_chunked, run_chunks
from tiltcan.offline.engine import process_log_batch, run_arrays, runs_in_chunks
from tiltcan.offline.frames import FrameArrays
from tiltcan.offline.plan import BatchPlan
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames
from tiltcan.sim.scenarios import SCENARIOS


def _three(src: Path, tmp: Path, chunk: int, out_suffix: str = ".log", **overrides: object) -> tuple[bytes, bytes, bytes]:
    """(stream, whole-log batch, chunked) output bytes; the three reports agree."""
    settings = load_settings(overrides=overrides or None)
    a, b, c = (tmp / f"{k}{out_suffix}" for k in ("stream", "whole", "chunked"))
    ra = process_log(src, a, settings)
    rb = process_log_batch(src, b, settings)
    rc = process_log_chunked(src, c, settings, chunk)
    for r in (rb, rc):
        assert (ra.counters, ra.reasons) == (r.counters, r.reasons)
        assert (ra.frames_in, ra.frames_out, ra.first_time, ra.last_time) == \
            (r.frames_in, r.frames_out, r.first_time, r.last_time)
    return a.read_bytes(), b.read_bytes(), c.read_bytes()


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_every_scenario_in_chunks(scenario: str, tmp_path: Path) -> None:
    src = _write(list(iter_frames(simulate(scenario, seconds=3.0, seed=12))), tmp_path / "in.log")
    stream, whole, chunks = _three(src, tmp_path, 997)
    assert len(stream) > 10_000
    assert stream == whole == chunks


@pytest.fixture(scope="module")
def faults_frames() -> list[can.Message]:
    return list(iter_frames(simulate("faults", seconds=12.5, seed=6)))


@pytest.mark.parametrize("suffix, out_suffix", [(".log", ".log"), (".blf", ".blf"), (".asc", ".asc"), (".log", ".csv")])
def test_fault_scenario_in_chunks_every_format(faults_frames, suffix: str, out_suffix: str, tmp_path: Path) -> None:
    src = _write(faults_frames, tmp_path / f"in{suffix}")
    stream, whole, chunks = _three(src, tmp_path, 4096, out_suffix)
    assert stream == whole == chunks


@pytest.mark.parametrize("seed", [1, 2])
def test_mangled_logs_in_small_chunks(seed: int, tmp_path: Path) -> None:
    src = _write(_mangled(seed), tmp_path / "in.log")
    stream, whole, chunks = _three(src, tmp_path, 13)
    assert stream == whole == chunks


def test_blf_of_another_shape_midway_continues_with_python_can(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An error frame two thirds in (another BLF object type): the numpy reader stops there and
    python-can's reader goes on from the frames already read."""
    from tiltcan.offline import chunk_io

    frames = list(iter_frames(simulate("sigmoid", seconds=3.0, seed=4)))
    k = 2 * len(frames) // 3
    frames.insert(k, can.Message(timestamp=frames[k].timestamp, arbitration_id=0x20000004, is_error_frame=True,
                                 is_extended_id=True, data=bytes(8)))
    src = _write(frames, tmp_path / "in.blf")
    monkeypatch.setattr(chunk_io, "BLF_BATCH_BYTES", 48 * 1000)  # ~1000 frames a batch: several before it
    stream, whole, chunks = _three(src, tmp_path, 700)
    assert stream == whole == chunks


def test_the_first_input_frame_last_in_the_log_is_flushed(tmp_path: Path) -> None:
    """Foreign frames, then one input frame at the very end: the stream's flush ticks once at
    its time (no later frame releases it); the chunked run flushes it with its last chunk."""
    frames = [can.Message(timestamp=0.001 * i, arbitration_id=0x555, is_extended_id=False, data=b"\x00")
              for i in range(50)]
    sensors = [f for f in iter_frames(simulate("sigmoid", seconds=0.2, seed=3)) if f.arbitration_id == 0x100]
    last = sensors[0]
    frames.append(can.Message(timestamp=0.05, arbitration_id=last.arbitration_id, is_extended_id=False,
                              data=last.data))
    src = _write(frames, tmp_path / "in.log")
    stream, whole, chunks = _three(src, tmp_path, 7)
    assert stream == whole == chunks
    assert stream.count(b"\n") >= 1  # the flushed tick's frames


def test_chunks_of_one_frame(tmp_path: Path) -> None:
    frames = [f for f in _mangled(3) if f.timestamp < 1.6]
    src = _write(frames, tmp_path / "in.log")
    stream, whole, chunks = _three(src, tmp_path, 1)
    assert stream == whole == chunks


@pytest.mark.parametrize("overrides", [
    {"estimation.primary": "kalman"},
    {"estimation.output_filter.enabled": True},
    {"inputs.pendulum.deadline_s": 0.004},
    {"estimation.turn.enabled": True},
    {"estimation.mount_offset": 0.37},
    # the still fusion with a calibrated accelerometer: the adaptive loop takes accel samples too
    {"estimation.accel.calibrated": True, "estimation.accel.offset_x": 0.03, "estimation.accel.offset_y": -0.02},
])
def test_settings_variants_in_chunks(faults_frames, overrides: dict, tmp_path: Path) -> None:
    src = _write(faults_frames[:25_000], tmp_path / "in.log")
    stream, whole, chunks = _three(src, tmp_path, 777, **overrides)
    assert stream == whole == chunks


@pytest.mark.parametrize("accel", [{}, {"estimation.accel.calibrated": True, "estimation.accel.offset_x": 0.03,
                                         "estimation.accel.offset_y": -0.02}])
def test_turn_compensation_in_chunks(accel: dict, tmp_path: Path) -> None:
    src = _write(list(iter_frames(simulate("turn", seconds=6.0, seed=13))), tmp_path / "in.log")
    stream, whole, chunks = _three(src, tmp_path, 1500, **accel)
    assert stream == whole == chunks


# -- boundaries placed where state crosses them -------------------------------------------

def _arrays(frames: list[can.Message]) -> FrameArrays:
    return FrameArrays.from_messages(frames)


@pytest.fixture(scope="module")
def mangled() -> FrameArrays:
    return _arrays(_mangled(1))


def _reference(fa: FrameArrays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out, _ = run_arrays(fa, load_settings())
    return out.t, out.fid, out.data


def _same(out, ref) -> bool:  # type: ignore[no-untyped-def]
    return out.t.size == ref[0].size and bool((out.t == ref[0]).all() and (out.fid == ref[1]).all()
                                              and (out.data == ref[2]).all())


def _positions(fa: FrameArrays) -> dict[str, list[int]]:
    """Frame positions where a boundary is hardest: inside the gyro gap (1.0-1.4 s), where a
    pendulum counter wraps (14 -> 0), right before and after the frame that releases a tick
    (the first at or after a due time), and right after a timestamp that went back."""
    t, fid = fa.t, fa.fid
    gap = [int(np.searchsorted(t, 1.2))]
    pend = np.flatnonzero((fid == 0x100) & ~fa.ext)
    counter = fa.data[pend, 1] & 0x0F
    wrap = pend[1:][(counter[1:] == 0) & (counter[:-1] == 14)]
    running = np.maximum.accumulate(t)
    due = running[0] + 0.010 * np.arange(150, 160)
    release = np.searchsorted(running, due)
    back = np.flatnonzero(np.diff(t) < 0) + 1
    return {"gap": gap, "counter wrap": wrap[:3].tolist(), "tick release": release.tolist(),
            "after release": (release + 1).tolist(), "time went back": (back[:3] + 1).tolist()}


@pytest.mark.parametrize("where", ["gap", "counter wrap", "tick release", "after release", "time went back"])
def test_boundary_placed_where_state_crosses(mangled: FrameArrays, where: str) -> None:
    at = _positions(mangled)[where]
    assert at, where
    assert _same(run_chunks(cut(mangled, at), load_settings()), _reference(mangled))


# -- each carried piece of state, dropped at a boundary, changes the bytes -----------------

def _dropping(piece: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Make run_chunk forget ``piece`` at every chunk boundary."""
    original = chunked.run_chunk

    def forgetful(fa, plan, ticks, carry, settings, last=False):  # type: ignore[no-untyped-def]
        if ticks.offset:  # not the first chunk
            if piece == "estimators":
                carry.bank = EstimatorBank(settings.estimation)
            elif piece == "input store":
                plan.inputs = BatchPlan(settings).inputs
            elif piece == "last input frames":
                carry.last = {k: (np.nan, np.nan, False) for k in carry.last}
            elif piece == "schedule":
                ticks.running = -np.inf
            elif piece == "alive counters":
                carry.counters = {k: 0 for k in carry.counters}
            elif piece == "counter sums":
                carry.totals = {}
            elif piece == "status":
                carry.initialised = False
            elif piece == "asin latch":
                carry.asin_at_last_diag = carry.asin_total = 0
        return original(fa, plan, ticks, carry, settings, last)

    monkeypatch.setattr(chunked, "run_chunk", forgetful)


PIECES = {  # piece: (log, settings) where dropping it shows
    "estimators": ("mangled", {}),
    "input store": ("mangled", {}),
    "last input frames": ("mangled", {}),
    "schedule": ("mangled", {}),
    "alive counters": ("mangled", {}),
    "counter sums": ("mangled", {}),
    # INIT vs INVALID: alg1 is nan after the pendulum's 1.2 s silence until its window refills
    "status": ("mangled", {"estimation.primary": "alg1"}),
    "asin latch": ("chirp", {}),  # the chirp's swings clip asin in alg1-3 (DiagAsinSaturated)
}


@pytest.fixture(scope="module")
def logs() -> dict[str, FrameArrays]:
    return {"mangled": _arrays(_mangled(2)), "chirp": _arrays(list(iter_frames(simulate("chirp", seconds=4.0, seed=12))))}


@pytest.mark.parametrize("piece", list(PIECES))
def test_each_carried_piece_is_needed(logs: dict[str, FrameArrays], piece: str, monkeypatch: pytest.MonkeyPatch) -> None:
    name, overrides = PIECES[piece]
    fa = logs[name]
    settings = load_settings(overrides=overrides or None)
    out, _ = run_arrays(fa, settings)
    ref = (out.t, out.fid, out.data)
    rng = random.Random(21)
    at = sorted(rng.sample(range(1, len(fa)), 40)) + [int(np.searchsorted(fa.t, x)) for x in (1.2, 2.5, 3.1, 3.25)]
    assert _same(run_chunks(cut(fa, at), settings), ref)  # with every piece carried
    _dropping(piece, monkeypatch)
    assert not _same(run_chunks(cut(fa, at), load_settings(overrides=overrides or None)), ref), piece


# -- the command -----------------------------------------------------------------------------

def test_process_chunk_frames_gives_the_same_log(tmp_path: Path) -> None:
    src = _write(list(iter_frames(simulate("sigmoid-ride", seconds=4.0, seed=14))), tmp_path / "in.log")
    assert main(["process", str(src), "-o", str(tmp_path / "a.log"), "-q"]) == 0
    assert main(["process", str(src), "-o", str(tmp_path / "b.log"), "-q", "--chunk-frames", "333"]) == 0
    assert (tmp_path / "a.log").read_bytes() == (tmp_path / "b.log").read_bytes()


def test_chunk_frames_refused_with_several_logs_and_below_one(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    src = _write(list(iter_frames(simulate("sigmoid", seconds=1.0, seed=1))), tmp_path / "in.log")
    copy_ = tmp_path / "in2.log"
    copy_.write_bytes(src.read_bytes())
    (tmp_path / "out").mkdir()
    assert main(["process", str(src), str(copy_), "-o", str(tmp_path / "out"), "--chunk-frames", "10"]) == 2
    assert main(["process", str(src), "-o", str(tmp_path / "o.log"), "--chunk-frames", "0"]) == 2
    err = capsys.readouterr().err
    assert "--chunk-frames: one input log only" in err and "--chunk-frames 0: must be at least 1" in err
    assert "Traceback" not in err


def test_long_logs_run_in_chunks_by_their_size(tmp_path: Path) -> None:
    big, small, blf = tmp_path / "day.log", tmp_path / "short.log", tmp_path / "day.blf"
    with big.open("wb") as f:
        f.truncate(40_000_000)  # sparse: ~1.1 M candump lines' worth
    small.write_bytes(b"(0.0) vcan0 100#00\n" * 1000)
    with blf.open("wb") as f:
        f.truncate(9_000_000)  # no BLF header: judged by its size, ~4 bytes a frame deflated at best
    real = _write(list(iter_frames(simulate("sigmoid", seconds=1.0, seed=1))), tmp_path / "short.blf")
    assert runs_in_chunks(big) and runs_in_chunks(blf)
    assert not runs_in_chunks(small) and not runs_in_chunks(real)  # a BLF's header counts its objects
    assert runs_in_chunks(small, chunk_frames=100)


def test_the_reader_cuts_candump_text_at_line_ends(tmp_path: Path) -> None:
    """The reader cuts candump text at line ends whatever the block size: lines across a
    block edge are read whole."""
    from tiltcan.offline import chunk_io

    frames = list(iter_frames(simulate("sigmoid", seconds=1.0, seed=2)))
    src = _write(frames, tmp_path / "in.log")
    whole = FrameArrays.from_messages(read_frames(src))
    old = chunk_io.BLOCK_BYTES
    try:
        chunk_io.BLOCK_BYTES = 1000  # ~25 lines a block, most cut mid-line
        got = list(chunk_io.iter_chunks(src, 100))
    finally:
        chunk_io.BLOCK_BYTES = old
    assert [len(c) for c in got[:-1]] == [100] * (len(got) - 1)
    joined = chunk_io._concat(got)
    assert (joined.t == whole.t).all() and (joined.fid == whole.fid).all() and (joined.data == whole.data).all()
