"""The batch engine against the streaming pipeline: byte-identical output logs.

The reference is ``tiltcan.logs.process_log`` (python-can's reader, ``Pipeline.feed``
frame by frame, the codec's encoder, python-can's writer); the batch engine shares
none of those code paths for reading, decoding, scheduling or encoding.
"""

from __future__ import annotations

import random
from pathlib import Path

import can
import pytest

from tiltcan.config import load_settings
from tiltcan.logs import FrameWriter, process_log
from tiltcan.offline.engine import process_log_batch
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames
from tiltcan.sim.scenarios import SCENARIOS

INPUT_FORMATS = (".log", ".asc", ".blf", ".csv", ".trc")


def _write(frames: list[can.Message], path: Path) -> Path:
    with FrameWriter(path) as w:
        for f in frames:
            w.write(f)
    return path


def _both(src: Path, tmp: Path, out_suffix: str = ".log", **overrides: object) -> tuple[bytes, bytes]:
    settings = load_settings(overrides=overrides or None)
    a, b = tmp / f"stream{out_suffix}", tmp / f"batch{out_suffix}"
    ra = process_log(src, a, settings)
    rb = process_log_batch(src, b, settings)
    assert ra.counters == rb.counters
    assert ra.reasons == rb.reasons
    assert (ra.frames_in, ra.frames_out, ra.first_time, ra.last_time) == \
        (rb.frames_in, rb.frames_out, rb.first_time, rb.last_time)
    return a.read_bytes(), b.read_bytes()


@pytest.fixture(scope="module")
def faults_frames() -> list[can.Message]:
    # the faults scenario: 2 % loss, bad CRCs, counter jumps, garbage, IMU silent 10-12 s
    return list(iter_frames(simulate("faults", seconds=12.5, seed=5)))


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_every_scenario_candump(scenario, tmp_path):
    src = _write(list(iter_frames(simulate(scenario, seconds=3.0, seed=11))), tmp_path / "in.log")
    stream, batch = _both(src, tmp_path)
    assert len(stream) > 10_000
    assert stream == batch


@pytest.mark.parametrize("suffix", INPUT_FORMATS)
def test_fault_scenario_every_input_format(faults_frames, suffix, tmp_path):
    src = _write(faults_frames, tmp_path / f"in{suffix}")
    stream, batch = _both(src, tmp_path)
    assert stream == batch


@pytest.mark.parametrize("out_suffix", [".asc", ".blf", ".csv"])
def test_fault_scenario_every_output_format(faults_frames, out_suffix, tmp_path):
    src = _write(faults_frames[:20_000], tmp_path / "in.log")
    stream, batch = _both(src, tmp_path, out_suffix)
    assert stream == batch


def _mangled(seed: int) -> list[can.Message]:
    """A sigmoid-ride log with every kind of bad input the streaming pipeline counts."""
    rng = random.Random(seed)
    frames = list(iter_frames(simulate("sigmoid-ride", seconds=4.0, seed=seed)))
    out: list[can.Message] = []
    for i, f in enumerate(frames):
        if 1.0 < f.timestamp < 1.4 and f.arbitration_id == 0x101:
            continue  # a gyro gap of 0.4 s (timeouts, a counter lap from time)
        if 2.0 < f.timestamp < 3.2 and f.arbitration_id == 0x100:
            continue  # the pendulum silent 1.2 s (INVALID, then back)
        r = rng.random()
        data = bytearray(f.data)
        if r < 0.01:
            data[0] ^= 0x5A  # bad CRC
        elif r < 0.015:
            data = data[:5]  # wrong DLC
        elif r < 0.02:
            out.append(f)  # the same frame again: repeated counter
        elif r < 0.025:
            f = can.Message(timestamp=f.timestamp - 0.05, arbitration_id=f.arbitration_id, data=data)  # went back
        elif r < 0.03:
            out.append(can.Message(timestamp=f.timestamp, arbitration_id=0x555, data=b"\xde\xad"))  # not ours
        elif r < 0.033:
            out.append(can.Message(timestamp=f.timestamp, arbitration_id=0x100, is_extended_id=True, data=data))
        elif r < 0.035:
            data[1] = (data[1] & 0xF0) | 0x0F  # counter 15: invalid
        elif r < 0.04:
            data[1] = (data[1] & 0xF0) | rng.randrange(15)  # counter jump (CRC now wrong unless redone)
            from tiltcan.wire.e2e import protect
            protect(f.arbitration_id, data)
        elif r < 0.042:
            data[2:5] = b"\x00\x00\x80"  # SNA value, CRC redone
            from tiltcan.wire.e2e import protect
            protect(f.arbitration_id, data)
        elif r < 0.044:
            data[2:5] = b"\xff\xff\x7f"  # out of range (8388.607 deg), CRC redone
            from tiltcan.wire.e2e import protect
            protect(f.arbitration_id, data)
        out.append(can.Message(timestamp=f.timestamp, arbitration_id=f.arbitration_id,
                               is_extended_id=f.is_extended_id, data=data))
    return out


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
@pytest.mark.parametrize("seed", [1, 2])
def test_mangled_logs(suffix, seed, tmp_path):
    src = _write(_mangled(seed), tmp_path / f"in{suffix}")
    stream, batch = _both(src, tmp_path)
    assert stream == batch


def test_error_remote_and_nan_frames_take_the_python_can_reader(tmp_path):
    frames = list(iter_frames(simulate("sigmoid", seconds=2.0, seed=3)))
    src = tmp_path / "in.log"
    _write(frames, src)
    lines = src.read_text().splitlines(keepends=True)
    lines.insert(500, "(0.700000) vcan0 20000080#0000000000000000\n")  # an error frame
    lines.insert(900, "(0.900000) vcan0 101#R\n")                       # a remote frame
    lines.insert(1300, "(nan) vcan0 100#0000000000000000 R\n")          # a timestamp that is not a number
    src.write_text("".join(lines))
    stream, batch = _both(src, tmp_path)
    assert stream == batch


@pytest.mark.parametrize("overrides", [
    {"estimation.primary": "alg2"},
    {"estimation.primary": "accel"},
    {"estimation.primary": "kalman"},  # the default until issue 10's adaptive became it
    # the adaptive primary's still fusion with a calibrated accelerometer, its mounting zero, and
    # the output FIR (then its value goes through the batch FIR, not exact: the boundary check applies)
    {"estimation.accel.calibrated": True, "estimation.accel.offset_x": 0.03, "estimation.accel.offset_y": -0.02},
    {"estimation.mount_offset": 0.37},
    {"estimation.primary": "adaptive", "estimation.output_filter.enabled": True},
    {"estimation.adaptive.nonlinear": False},
    {"inputs.gyro.e2e": False},
    {"inputs.pendulum.deadline_s": 0.004},
    {"estimation.output_filter.enabled": True},
    {"outputs.estimate_cycle_ms": 7},
    {"estimation.kalman.engine": "filterpy"},
    {"estimation.kalman.measurement": "alg3", "estimation.alg3.n": 0.02},
    {"estimation.kalman.measurement": "accel", "estimation.kalman.update_hz": 0},
])
def test_settings_variants(faults_frames, overrides, tmp_path):
    src = _write(faults_frames[:25_000], tmp_path / "in.log")
    stream, batch = _both(src, tmp_path, **overrides)
    assert stream == batch


@pytest.mark.parametrize("overrides", [
    {"supervision.enabled": True, "supervision.interval_s": 2.0, "supervision.window_s": 2.0,
     "supervision.apply_after_s": 0.5, "supervision.warmup_s": 0.5},
])
def test_what_the_twins_do_not_model_runs_the_stream(overrides, tmp_path):
    """Live supervision changes the estimates in ways the batch twins do not model
    (turn compensation they do: tests/logs/test_batch_turn.py): the batch engine must hand those logs to the streaming pipeline, same bytes.
    Each must change the output (else the override tested nothing)."""
    src = _write(list(iter_frames(simulate("turn", seconds=8.0, seed=3))), tmp_path / "turn.log")
    stream, batch = _both(src, tmp_path, **overrides)
    assert stream == batch
    (tmp_path / "plain").mkdir()
    plain, _ = _both(src, tmp_path / "plain")
    assert plain != stream


def test_adaptive_still_fusion_runs_in_the_batch_engine_with_the_same_bytes(tmp_path):
    """The adaptive primary through a still hold with its still fusion on a calibrated
    accelerometer: the batch engine's own path (its twin runs the streaming estimator object),
    not a fallback to the stream; same bytes; and TiltAngle differs from the Kalman filter's."""
    from tiltcan.offline.engine import batch_models

    src = _write(list(iter_frames(simulate("static", seconds=10.0, seed=7))), tmp_path / "static.log")
    over = {"estimation.primary": "adaptive", "estimation.accel.calibrated": True,
            "estimation.accel.offset_x": 0.03, "estimation.accel.offset_y": -0.02}
    assert load_settings(overrides=over).estimation.primary == "adaptive"
    assert batch_models(load_settings(overrides=over))
    stream, batch = _both(src, tmp_path, **over)
    assert stream == batch
    (tmp_path / "kalman").mkdir()
    kalman, _ = _both(src, tmp_path / "kalman", **{**over, "estimation.primary": "kalman"})
    assert kalman != batch


def test_a_frame_perturbed_changes_the_output(faults_frames, tmp_path):
    """The comparison can fail: one pendulum value changed gives a different batch output."""
    frames = faults_frames[:20_000]
    src = _write(frames, tmp_path / "in.log")
    _, before = _both(src, tmp_path)
    i = next(k for k, f in enumerate(frames) if f.arbitration_id == 0x100 and f.timestamp > 2.0)
    data = bytearray(frames[i].data)
    data[4] ^= 0x10
    from tiltcan.wire.e2e import protect
    protect(0x100, data)
    frames = frames[:i] + [can.Message(timestamp=frames[i].timestamp, arbitration_id=0x100, data=data)] + frames[i + 1:]
    src2 = _write(frames, tmp_path / "in2.log")
    stream, after = _both(src2, tmp_path)
    assert stream == after and after != before


def test_empty_log_fails_the_same(tmp_path):
    src = tmp_path / "empty.log"
    src.write_text("")
    errors = []
    for run in (process_log, process_log_batch):
        with pytest.raises(Exception) as exc:
            run(src, tmp_path / "o.log", load_settings())
        errors.append(str(exc.value))
    assert errors[0] == errors[1] and "no CAN frames" in errors[0]


def test_the_twins_are_what_runs_and_replay_agrees(faults_frames):
    """auto takes issue 9's batch twins on an ordinary log; the streaming replay gives the same bytes."""
    import numpy as np

    from tiltcan.offline.engine import run_arrays
    from tiltcan.offline.frames import FrameArrays

    fa = FrameArrays.from_messages(faults_frames)
    settings = load_settings()
    auto, used = run_arrays(fa, settings)
    replay, _ = run_arrays(fa, settings, estimators="replay")
    assert used.estimators == "twins"
    assert np.array_equal(auto.data, replay.data) and np.array_equal(auto.t, replay.t)
