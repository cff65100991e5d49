"""Acceptance 1 of issue 20: a VW MQB log (the whole car's traffic, speed and yaw rate only in
ESP_21 / ESP_02, tiltcan's sensors at 0x140-0x143) through config/vehicles/vw_mqb.toml with
the default settings (turn compensation auto) and the rig's own calibration: TiltAngle, as
``tiltcan process`` writes it and cantools decodes it, within 0.1 deg RMS in the steady
turn and 0.15 deg in the S-bend and the roundabout, for adaptive and kalman."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tiltcan.cli import main
from tests.vehicle.cartraffic import VW_MAP, vw_log
from tests.vehicle.conftest import outputs

BOUND = {"turn": 0.10, "s-bend": 0.15, "roundabout": 0.15}
SEED = 41  # report seed (tuning was on 3 and 101)


@pytest.fixture(scope="module")
def params(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("vwparams")
    cal, out = d / "cal.log", d / "params.toml"
    assert main(["simulate", "--scenario", "calibration", "--seed", "31", "-o", str(cal), "--quiet"]) == 0
    assert main(["calibrate", str(cal), "-o", str(out), "-q"]) == 0
    return out


@pytest.fixture(scope="module", params=list(BOUND))
def vw_turn_log(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    from tiltcan.sim import simulate

    log = tmp_path_factory.mktemp("vw") / f"{request.param}.log"
    traffic = vw_log(simulate(request.param, None, None, SEED, None), log, car=True, seed=SEED)
    assert traffic is not None and traffic.rate > 2000
    return request.param, log


@pytest.mark.parametrize("primary", ["adaptive", "kalman"])
def test_tilt_angle_in_turns_from_the_vehicles_own_messages(vw_turn_log, primary: str, params: Path,
                                                            tmp_path: Path) -> None:
    scenario, log = vw_turn_log
    out = tmp_path / "out.log"
    assert main(["process", str(log), "-o", str(out), "-q", "--config", str(VW_MAP), "--params", str(params),
                 "--set", f"estimation.primary={primary}"]) == 0
    truth = np.load(str(log) + ".truth.npz")
    est = outputs(out)["TiltEstimate"]
    t = np.array([ts for ts, _ in est])
    angle = np.array([v["TiltAngle"] for _, v in est], dtype=float)
    assert all(v["TiltStatus"] == 0 for ts, v in est if ts > 2.0)  # OK: compensation ACTIVE throughout
    keep = t > 1.0
    err = angle[keep] - np.interp(t[keep], truth["t"], truth["theta_deg"])
    rms = float(np.sqrt(np.mean(err ** 2)))
    print(f"{scenario} {primary}: TiltAngle {rms:.3f} deg RMS, max {np.abs(err).max():.3f}")
    assert rms <= BOUND[scenario], rms
