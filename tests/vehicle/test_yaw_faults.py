"""Acceptance 4 of issue 20: faults on the VW yaw message (ESP_02) make the yaw input invalid,
counted per reason in TiltDiagD; with turn compensation on, DiagTurnCompensation is NO_INPUTS
and TiltStatus DEGRADED while moving, and both recover when ESP_02 is good again.
Scored on the frames ``tiltcan process`` writes, decoded by cantools."""

from __future__ import annotations

from pathlib import Path

import pytest

from tiltcan.cli import main
from tests.vehicle.cartraffic import BAD_CHECKSUM, FROZEN_COUNTER, QUALITY_INVALID, vw_log
from tests.vehicle.conftest import outputs

WINDOWS = ((7.0, 8.0, BAD_CHECKSUM), (9.5, 10.5, FROZEN_COUNTER), (12.0, 13.0, QUALITY_INVALID))
COUNTER_OF = {BAD_CHECKSUM: "DiagInputChecksum", FROZEN_COUNTER: "DiagInputCounter", QUALITY_INVALID: "DiagInputQuality"}
NO_INPUTS, ACTIVE = 2, 1
OK, DEGRADED = 0, 1


@pytest.fixture(scope="module")
def processed(tmp_path_factory: pytest.TempPathFactory, vw_map: Path) -> dict:
    from tiltcan.sim import simulate

    d = tmp_path_factory.mktemp("yawfaults")
    log = d / "turn.log"
    vw_log(simulate("turn", 15.0, None, 11, None), log, car=False, seed=11, truth=False, yaw_faults=WINDOWS)
    out = d / "out.log"
    assert main(["process", str(log), "-o", str(out), "--config", str(vw_map), "-q",
                 "--set", "estimation.turn.enabled=true"]) == 0
    return outputs(out)


def _at(rows: list, t: float) -> dict:
    return next(v for ts, v in rows if ts >= t)


@pytest.mark.parametrize("t0,t1,kind", WINDOWS)
def test_each_fault_counts_its_reason_only(processed: dict, t0: float, t1: float, kind: str) -> None:
    diag = processed["TiltDiagD"]
    before, after = _at(diag, t0 - 0.05), _at(diag, t1 + 0.2)
    for k, name in COUNTER_OF.items():
        grew = after[name] - before[name]
        if k == kind:
            assert 95 <= grew <= 101, (name, grew)  # ESP_02 at 100 Hz for 1 s: every frame rejected
        else:
            assert grew == 0, (name, grew)


@pytest.mark.parametrize("t0,t1,kind", WINDOWS)
def test_turn_compensation_and_status_follow_the_yaw_input(processed: dict, t0: float, t1: float, kind: str) -> None:
    est, diag_b, diag_d = processed["TiltEstimate"], processed["TiltDiagB"], processed["TiltDiagD"]
    inside = [v for ts, v in est if t0 + 0.15 <= ts < t1]
    assert inside and all(v["TiltStatus"] == DEGRADED for v in inside)
    assert all(v["DiagTurnCompensation"] == NO_INPUTS for ts, v in diag_b if t0 + 0.15 <= ts < t1)
    assert all(v["DiagYawTimeout"] == 1 for ts, v in diag_d if t0 + 0.15 <= ts < t1)
    recovered = [v for ts, v in est if t1 + 0.3 <= ts < t1 + 1.0]
    assert recovered and all(v["TiltStatus"] == OK for v in recovered)
    assert all(v["DiagTurnCompensation"] == ACTIVE for ts, v in diag_b if t1 + 0.3 <= ts < t1 + 1.0)


def test_before_the_faults_everything_is_active(processed: dict) -> None:
    est, diag_b = processed["TiltEstimate"], processed["TiltDiagB"]
    assert all(v["TiltStatus"] == OK for ts, v in est if 4.0 <= ts < 7.0)
    assert all(v["DiagTurnCompensation"] == ACTIVE for ts, v in diag_b if 4.0 <= ts < 7.0)
