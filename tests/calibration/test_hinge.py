"""`tiltcan calibrate --hinge`: the hinge's yaw from a log with three stops from 10 m/s (issue 24: to 0.3 deg)."""

from __future__ import annotations

import pytest

from tiltcan.cli import main
from tiltcan.config import load_settings
from tiltcan.sim import Rig, simulate
from tiltcan.sim.logwriter import write_log


@pytest.mark.slow
def test_the_hinge_yaw_is_identified_to_03_deg_from_three_stops_and_read_back(tmp_path, capsys):
    log = tmp_path / "stops.log"
    write_log(simulate("stops", seed=7, rig=Rig(hinge_yaw_deg=-2.5, pitch_deg_per_ms2=0.0)), log, truth=False)
    out = tmp_path / "hinge.toml"
    assert main(["calibrate", "--hinge", str(log), "-o", str(out)]) == 0
    assert "hinge: yaw" in capsys.readouterr().err
    settings = load_settings(params=out)
    assert abs(settings.estimation.mounting.hinge_yaw - (-2.5)) <= 0.3


def test_a_log_without_speed_or_braking_is_refused_in_one_line(tmp_path, capsys):
    log = tmp_path / "rig.log"
    write_log(simulate("static", seconds=3.0, seed=1), log, truth=False)
    rc = main(["calibrate", "--hinge", str(log), "-o", str(tmp_path / "h.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "VehicleSpeed" in err[0] and "stops" in err[0]
    log2 = tmp_path / "turn.log"
    write_log(simulate("turn", seconds=8.0, seed=1), log2, truth=False)  # moving, but no stop
    rc = main(["calibrate", "--hinge", str(log2), "-o", str(tmp_path / "h.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "braking" in err[0]
    assert not (tmp_path / "h.toml").exists()
