"""DiagTurnCompensation and TiltStatus through the pipeline, on simulated vehicle frames."""

from __future__ import annotations

import pytest

from tiltcan.config import load_settings
from tiltcan.logs import run_frames
from tiltcan.pipeline import Pipeline
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames

STATUS = {0: "OK", 1: "DEGRADED", 2: "INVALID", 3: "INIT"}
TURN = {0: "OFF", 1: "ACTIVE", 2: "NO_INPUTS"}
SPEED_ID, YAW_ID = 0x104, 0x105


@pytest.fixture(scope="module")
def frames():
    return list(iter_frames(simulate("turn", seconds=10.0, seed=0)))


def _run(frames, enabled: bool):
    p = Pipeline(load_settings(overrides={"estimation.turn.enabled": enabled}))
    return p, list(run_frames(p, frames))


def _series(p, out, message, signal):
    m = p.codec.message(message)
    return [(f.timestamp, m.decode(bytes(f.data), decode_choices=False)[signal])
            for f in out if f.arbitration_id == m.frame_id]


def _at(series, t0, t1):
    return {v for t, v in series if t0 <= t < t1}


@pytest.mark.parametrize("enabled", [True, "auto"])
def test_active_with_both_inputs_and_no_inputs_degraded_when_speed_stops_while_moving(frames, enabled):
    cut = [f for f in frames if not (f.arbitration_id == SPEED_ID and f.timestamp > 8.0)]
    p, out = _run(cut, enabled)
    turn = _series(p, out, "TiltDiagB", "DiagTurnCompensation")
    status = _series(p, out, "TiltEstimate", "TiltStatus")
    assert {TURN[v] for v in _at(turn, 2.0, 8.0)} == {"ACTIVE"}
    assert {TURN[v] for v in _at(turn, 8.2, 10.0)} == {"NO_INPUTS"}
    assert {STATUS[v] for v in _at(status, 2.0, 8.0)} == {"OK"}
    assert {STATUS[v] for v in _at(status, 8.2, 10.0)} == {"DEGRADED"}  # 10 m/s when last seen
    angle = _series(p, out, "TiltEstimate", "TiltAngle")
    assert all(v == v for t, v in angle if t > 8.2)  # outputs keep flowing


def test_no_inputs_but_ok_when_last_seen_standing(frames):
    """Speed frames stop while the vehicle stands (speed 0 at t < 1.5 s): known stationary."""
    cut = [f for f in frames if not (f.arbitration_id == SPEED_ID and f.timestamp > 1.0)]
    p, out = _run(cut, True)
    turn = _series(p, out, "TiltDiagB", "DiagTurnCompensation")
    status = _series(p, out, "TiltEstimate", "TiltStatus")
    assert {TURN[v] for v in _at(turn, 1.2, 2.5)} == {"NO_INPUTS"}
    assert {STATUS[v] for v in _at(status, 1.2, 2.5)} == {"OK"}


def test_never_seen_speed_is_degraded_and_yaw_missing_too(frames):
    p, out = _run([f for f in frames if f.arbitration_id != SPEED_ID], True)
    assert {STATUS[v] for v in _at(_series(p, out, "TiltEstimate", "TiltStatus"), 1.0, 10.0)} == {"DEGRADED"}
    p, out = _run([f for f in frames if not (f.arbitration_id == YAW_ID and f.timestamp > 5.0)], True)
    assert {TURN[v] for v in _at(_series(p, out, "TiltDiagB", "DiagTurnCompensation"), 5.2, 10.0)} == {"NO_INPUTS"}
    assert {STATUS[v] for v in _at(_series(p, out, "TiltEstimate", "TiltStatus"), 5.2, 10.0)} == {"DEGRADED"}


def test_auto_without_vehicle_frames_is_off_and_todays_outputs(frames):
    """The default auto on a rig that never sends VehicleSpeed/YawRate: OFF, the bytes of false."""
    rig = [f for f in frames if f.arbitration_id not in (SPEED_ID, YAW_ID)]
    p, out = _run(rig, "auto")
    q, base = _run(rig, False)
    assert {TURN[v] for _, v in _series(p, out, "TiltDiagB", "DiagTurnCompensation")} == {"OFF"}
    assert [(f.arbitration_id, bytes(f.data), f.timestamp) for f in out] == \
           [(f.arbitration_id, bytes(f.data), f.timestamp) for f in base]


def test_not_configured_is_off_and_the_outputs_are_todays(frames):
    """With estimation.turn.enabled false, the vehicle's frames change no output byte."""
    p, out = _run(frames, False)
    q, base = _run([f for f in frames if f.arbitration_id not in (SPEED_ID, YAW_ID)], False)
    assert {TURN[v] for _, v in _series(p, out, "TiltDiagB", "DiagTurnCompensation")} == {"OFF"}
    assert [(f.arbitration_id, bytes(f.data), f.timestamp) for f in out] == \
           [(f.arbitration_id, bytes(f.data), f.timestamp) for f in base]
    assert {STATUS[v] for v in _at(_series(p, out, "TiltEstimate", "TiltStatus"), 1.0, 10.0)} == {"OK"}


def test_saturated_yaw_is_counted_in_the_report(frames):
    from tiltcan.wire import Codec

    codec = Codec()
    bad = [codec.encode("YawRate", {"YawRate": 250.0}, f.timestamp, counter=f.data[1] & 0x0F)
           if f.arbitration_id == YAW_ID and 6.0 < f.timestamp < 6.5 else f for f in frames]
    p, out = _run(bad, True)
    assert p.reasons.get("turn compensation: yaw_saturated", 0) >= 40
    turn = _series(p, out, "TiltDiagB", "DiagTurnCompensation")
    assert {TURN[v] for v in _at(turn, 6.1, 7.4)} == {"NO_INPUTS"}
