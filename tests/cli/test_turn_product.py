"""Issue 20, acceptance 1 on tiltcan's own frames: the TiltAngle that `tiltcan process` writes
in a turn, with the default settings (``estimation.turn.enabled = "auto"``), for ``adaptive``
(the default primary) and ``kalman``.

Everything through the CLI in-process: simulate -> calibrate (the rig's own calibration log,
as a user identifies the pendulum once) -> process --params -> the output log decoded
(E2E checked) and scored against the simulator's truth. The vehicle scenarios' rig has its
pendulum 0.2 m above the roll axis (lever 0.0204 s^2), which the shipped defaults (lever 0)
do not know: with the bare defaults the turn scores 0.09-0.11 deg, the S-bend 0.13-0.17
(seeds 0, 1); the bounds below are the issue's, checked on seeds kept apart from those.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tiltcan.cli import main
from tiltcan.evaluation import decode_outputs, load_truth, score
from tiltcan.logs import read_frames
from tiltcan.wire.contract import TURN_COMPENSATION

BOUNDS = {"turn": 0.1, "s-bend": 0.15, "roundabout": 0.15}  # deg RMS, issue 20 acceptance 1
SEED = 7  # a report seed (0 and 1 were looked at while building this)


@pytest.fixture(scope="module")
def params(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("rig")
    cal = tmp / "cal.log"
    assert main(["simulate", "--scenario", "calibration", "--seed", "31", "-o", str(cal), "--quiet"]) == 0
    out = tmp / "params.toml"
    assert main(["calibrate", str(cal), "-o", str(out), "-q"]) == 0
    return out


def _tilt_angle_rms(out: Path, truth: Path) -> tuple[float, np.ndarray]:
    series, bad = decode_outputs(read_frames(out))
    assert bad == 0
    rms = next(s.rms for s in score(series, load_truth(truth)) if s.signal == "TiltAngle")
    return rms, series["DiagTurnCompensation"].value


@pytest.mark.parametrize("primary", ["adaptive", "kalman"])
@pytest.mark.parametrize("scenario", sorted(BOUNDS))
def test_tilt_angle_in_turns_with_the_defaults(scenario, primary, params, tmp_path) -> None:
    log = tmp_path / "in.log"
    assert main(["simulate", "--scenario", scenario, "--seed", str(SEED), "-o", str(log), "--quiet"]) == 0
    out = tmp_path / "out.log"
    argv = ["process", str(log), "-o", str(out), "-q", "--params", str(params)]
    if primary != "adaptive":
        argv += ["--set", f"estimation.primary={primary}"]
    assert main(argv) == 0
    rms, diag = _tilt_angle_rms(out, log.with_name(log.name + ".truth.npz"))
    assert (diag == TURN_COMPENSATION["ACTIVE"]).mean() > 0.6  # auto switched it on
    assert rms <= BOUNDS[scenario], (scenario, primary, rms)


def test_bare_defaults_compensate_and_false_does_not(tmp_path) -> None:
    """No params file at all: the default auto still takes the 18.8 deg turn out (the rig
    mismatch costs transients, not the turn); enabled = false leaves it in."""
    log = tmp_path / "turn.log"
    assert main(["simulate", "--scenario", "turn", "--seed", str(SEED), "-o", str(log), "--quiet"]) == 0
    truth = log.with_name(log.name + ".truth.npz")
    out = tmp_path / "out.log"
    assert main(["process", str(log), "-o", str(out), "-q"]) == 0
    assert _tilt_angle_rms(out, truth)[0] <= 0.15
    assert main(["process", str(log), "-o", str(out), "-q", "--set", "estimation.turn.enabled=false"]) == 0
    assert _tilt_angle_rms(out, truth)[0] > 5.0
