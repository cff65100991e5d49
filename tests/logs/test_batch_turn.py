"""Turn compensation in the batch engine (issue 20): byte-identical to the streaming pipeline.

The reference is ``tiltcan.logs.process_log`` (``Pipeline.feed`` frame by frame, the bank's
own TurnCompensation per sample) with the default ``estimation.turn.enabled = "auto"``; the
batch engine computes beta in one pass ahead of the estimators (tiltcan.offline.turn, its loop
compiled) and the estimators' twins add it. Also: the compiled pass equals the object's own
methods bit for bit, including the hand-overs (a slipping wheel's |f| mismatch, a saturated
yaw gyro), and the adaptive kernel equals the streaming AdaptiveTilt with turn inputs.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import can
import numpy as np
import pytest

from tiltcan.config import load_settings
from tiltcan.estimation.batch.adaptive import adaptive_angles
from tiltcan.estimation.settings import EstimationSettings, TurnSettings
from tiltcan.estimation.turn import TurnCompensation
from tiltcan.evaluation import decode_outputs
from tiltcan.logs import FrameWriter, process_log, read_frames
from tiltcan.offline import turn as batch_turn
from tiltcan.offline.engine import process_log_batch
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames
from tiltcan.wire.contract import TILT_STATUS, TURN_COMPENSATION

SPEED_ID, YAW_ID = 0x104, 0x105


def _write(frames: list[can.Message], path: Path) -> Path:
    with FrameWriter(path) as w:
        for f in frames:
            w.write(f)
    return path


def _both(src: Path, tmp: Path, **overrides: object) -> bytes:
    settings = load_settings(overrides=overrides or None)
    a, b = tmp / "stream.log", tmp / "batch.log"
    ra = process_log(src, a, settings)
    rb = process_log_batch(src, b, settings)
    assert ra.counters == rb.counters
    assert ra.reasons == rb.reasons
    assert a.read_bytes() == b.read_bytes()
    return a.read_bytes()


@pytest.mark.parametrize("scenario,primary", [("turn", "adaptive"), ("s-bend", "kalman"),
                                              ("roundabout", "adaptive"), ("turn-braking", "adaptive"),
                                              ("turn-slip", "adaptive")])
def test_vehicle_scenarios_byte_identical(scenario, primary, tmp_path) -> None:
    src = _write(list(iter_frames(simulate(scenario, seed=3))), tmp_path / "in.log")
    _both(src, tmp_path, **{"estimation.primary": primary})
    series, _ = decode_outputs(read_frames(tmp_path / "batch.log"))
    assert (series["DiagTurnCompensation"].value == TURN_COMPENSATION["ACTIVE"]).mean() > 0.5


def test_stale_speed_and_yaw_mid_log(tmp_path) -> None:
    """Speed silent 9.0-10.5 s, yaw 13.0-13.4 s, inside the turn: NO_INPUTS and DEGRADED (moving)
    then ACTIVE again; batch and stream the same bytes."""
    frames = [f for f in iter_frames(simulate("turn", seed=4))
              if not (f.arbitration_id == SPEED_ID and 9.0 <= f.timestamp < 10.5)
              and not (f.arbitration_id == YAW_ID and 13.0 <= f.timestamp < 13.4)]
    _both(_write(frames, tmp_path / "in.log"), tmp_path)
    s, _ = decode_outputs(read_frames(tmp_path / "batch.log"))
    diag, status = s["DiagTurnCompensation"], s["TiltStatus"]

    def at(series, t0, t1):
        return series.value[(series.t >= t0) & (series.t < t1)]

    for t0, t1 in ((9.3, 10.4), (13.2, 13.35)):
        assert (at(diag, t0, t1) == TURN_COMPENSATION["NO_INPUTS"]).all()
        assert (at(status, t0, t1) == TILT_STATUS["DEGRADED"]).all()
    for t0, t1 in ((7.0, 8.9), (11.0, 12.9), (14.0, 15.0)):
        assert (at(diag, t0, t1) == TURN_COMPENSATION["ACTIVE"]).all()
        assert (at(status, t0, t1) == TILT_STATUS["OK"]).all()


def test_auto_without_vehicle_frames_is_todays_output_and_true_waits_for_them(tmp_path) -> None:
    src = _write([f for f in iter_frames(simulate("turn", seconds=6.0, seed=2))
                  if f.arbitration_id not in (SPEED_ID, YAW_ID)], tmp_path / "rig.log")
    auto = _both(src, tmp_path)
    off = tmp_path / "off.log"
    process_log_batch(src, off, load_settings(overrides={"estimation.turn.enabled": False}))
    assert auto == off.read_bytes()
    _both(src, tmp_path, **{"estimation.turn.enabled": True})
    s, _ = decode_outputs(read_frames(tmp_path / "batch.log"))
    assert (s["DiagTurnCompensation"].value == TURN_COMPENSATION["NO_INPUTS"]).all()


def _pass_inputs(scenario: str, seed: int, saturate: tuple[float, float] | None = None,
                 stop: tuple[float, float] | None = None, jump: tuple[float, float] | None = None):
    """The input streams of a simulated log as the batch engine's turn pass reads them; ``stop``:
    speed 0 from .. to (s), the yaw rate 0.3 deg/s there (a standstill: the yaw bias is learnt)."""
    from tiltcan.offline.inputs import InputStream

    r = simulate(scenario, seed=seed)
    yaw = r.yaw_dps.copy()
    if saturate is not None:
        yaw[(r.yaw_t >= saturate[0]) & (r.yaw_t < saturate[1])] = 250.0
    speed = r.speed_mps.copy()
    if jump is not None:  # a wheel slipping: +5 m/s from one frame to the next (speed_rate)
        speed[(r.speed_t >= jump[0]) & (r.speed_t < jump[1])] += 5.0
    if stop is not None:
        speed[(r.speed_t >= stop[0]) & (r.speed_t < stop[1])] = 0.0
        yaw[(r.yaw_t >= stop[0]) & (r.yaw_t < stop[1])] = 0.3
    cols = {"pendulum": (r.pendulum_t, {"PendulumAngle": r.pendulum_deg}),
            "accel": (r.accel_t, {"AccelX": r.accel_x, "AccelY": r.accel_y}),
            "speed": (r.speed_t, {"VehicleSpeed": speed}), "yaw": (r.yaw_t, {"YawRate": yaw})}
    t_all = np.concatenate([c[0] for c in cols.values()])
    rank = np.empty(t_all.size, dtype=np.int64)
    rank[np.argsort(t_all, kind="stable")] = np.arange(t_all.size)  # file position: by time
    streams, k = {}, 0
    for name, (t, values) in cols.items():
        streams[name] = InputStream(name, rank[k:k + t.size], t, np.full(t.size, np.nan), values)
        k += t.size
    return streams, t_all.size


@pytest.mark.parametrize("scenario,saturate,stop,jump", [
    ("turn-slip", None, None, None), ("turn", (9.0, 9.5), None, None), ("roundabout", None, None, None),
    ("turn", None, (2.0, 4.0), None), ("turn", None, None, (6.0, 7.0))])
def test_compiled_pass_equals_the_objects_methods(scenario, saturate, stop, jump) -> None:
    if batch_turn.run_turn is None:  # as test_adaptive_batch's kernel check: a failure under CI=true
        reason = "tiltcan.offline._turn_kernel is not built (reinstall: make venv)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true: {reason}", pytrace=False)
        pytest.skip(reason)
    streams, n = _pass_inputs(scenario, 1, saturate, stop, jump)
    s = dataclasses.replace(EstimationSettings(), turn=TurnSettings())
    fast, slow = batch_turn.turn_pass(s, streams, n), batch_turn.turn_pass(s, streams, n, fast=False)
    for name in ("beta", "beta_lp", "beta_rad", "stiffness", "a_beta", "active", "speed", "made"):
        assert np.array_equal(getattr(fast, name), getattr(slow, name), equal_nan=True), name
    assert fast.counts == slow.counts
    assert fast.state.yaw_bias == slow.state.yaw_bias
    for attr in ("_v_t", "_v", "_slope", "_r_t", "_r", "_still_since", "_yaw_sum", "_yaw_n", "_hold_until"):
        assert np.array_equal(getattr(fast.state, attr), getattr(slow.state, attr), equal_nan=True), attr
    assert list(fast.state._speeds) == list(slow.state._speeds)  # the slope window carried to a next chunk
    if stop:  # the standstill's yaw samples went to on_yaw: its bias learnt, and the same
        assert fast.state.yaw_bias == pytest.approx(0.3, abs=0.01)
    reason = {"turn-slip": "force_mismatch", "roundabout": None,
              "turn": "yaw_saturated" if saturate else "speed_rate" if jump else None}[scenario]
    if reason:  # the hand-over ran
        assert fast.counts[reason] > 0
    assert np.abs(fast.beta).max() > 10.0


def test_adaptive_kernel_with_turn_inputs_equals_the_streaming_object() -> None:
    """``adaptive_angles`` compiled vs AdaptiveTilt's methods, beta / stiffness / LP(beta) of a
    real compensator at every pendulum sample (the nonlinear model about the apparent vertical,
    the still fusion with a calibrated accelerometer rotated by beta)."""
    from tiltcan.estimation.settings import AccelSettings

    r = simulate("turn", seed=6)
    s = dataclasses.replace(EstimationSettings(), accel=AccelSettings(calibrated=True, offset_x=0.03, offset_y=-0.02))
    comp = TurnCompensation(TurnSettings(enabled=True), s.pendulum)
    ev = sorted([(t, 0, v, 0.0) for t, v in zip(r.pendulum_t.tolist(), r.pendulum_deg.tolist())]
                + [(t, 1, v, 0.0) for t, v in zip(r.gyro_t.tolist(), r.gyro_dps.tolist())]
                + [(t, 2, x, y) for t, x, y in zip(r.accel_t.tolist(), r.accel_x.tolist(), r.accel_y.tolist())]
                + [(t, 3, v, 0.0) for t, v in zip(r.speed_t.tolist(), r.speed_mps.tolist())]
                + [(t, 4, v, 0.0) for t, v in zip(r.yaw_t.tolist(), r.yaw_dps.tolist())])
    kind, t, a, b, fs, lp = [], [], [], [], [], []
    for tt, k, x, y in ev:
        if k == 3:
            comp.on_speed(tt, x)
            continue
        if k == 4:
            comp.on_yaw(tt, x)
            continue
        if k == 0:
            comp.advance(tt, x)
            y = comp.beta_rad
        elif k == 2:
            comp.on_accel(tt, x, y)
        kind.append(k), t.append(tt), a.append(x), b.append(y)
        fs.append(comp.stiffness if k == 0 else 1.0), lp.append(comp.beta_lp if k == 0 else 0.0)
    cols = (np.asarray(kind, dtype=np.int8), np.asarray(t), np.asarray(a), np.asarray(b))
    turn = (np.asarray(fs), np.asarray(lp))
    reads = np.arange(0, len(kind), 7)
    fast = adaptive_angles(s, *cols, reads=reads, turn=turn)
    assert np.array_equal(fast, adaptive_angles(s, *cols, reads=reads, turn=turn, fast=False), equal_nan=True)
    assert np.abs(np.asarray(b)).max() > 0.3  # it saw the turn
    no_beta = np.where(cols[0] == 0, 0.0, cols[3])
    plain = adaptive_angles(s, *cols[:3], no_beta, reads=reads)  # the same samples, no compensation
    assert np.nanmax(np.abs(plain - fast)) > 10.0
