"""``tiltcan calibrate --fit accel``: the accelerometer's offsets from still holds (issue 10)."""

from __future__ import annotations

import dataclasses

import pytest

from tiltcan.calibration.accel import fit_accel
from tiltcan.calibration.data import CalibrationError, Segment
from tiltcan.cli import main
from tiltcan.config import load_settings
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import write_log
from tiltcan.sim.scenarios import get_scenario
from tiltcan.sim.sensors import AccelSpec


def _segment(r) -> Segment:
    return Segment("log", "", r.pendulum_t, r.pendulum_deg, r.gyro_t, r.gyro_dps, r.accel_t, r.accel_x,
                   r.accel_y, r.pot_t, r.pot_deg)


@pytest.mark.parametrize("bias", [(0.05, -0.04), (-0.2, 0.1)])
def test_the_fit_recovers_the_simulated_offsets(bias) -> None:
    spec = get_scenario("calibration-holds")
    sensors = dataclasses.replace(spec.sensors, accel=AccelSpec(bias_x_ms2=bias[0], bias_y_ms2=bias[1]))
    fit = fit_accel([_segment(simulate(spec, seed=11, sensors=sensors))])
    # 4 holds of 40 s: ~0.0001 m/s^2 (0.0006 deg) on x, ~0.00025 on y (sin of +-10, +-30 deg)
    for got, true, sigma in ((fit.offset_x, bias[0], fit.offset_x_sigma), (fit.offset_y, bias[1], fit.offset_y_sigma)):
        assert abs(got - true) < 4 * sigma, (got, true, sigma)
        assert sigma < 0.001
    assert fit.rms_after_deg < 0.2 * fit.rms_before_deg
    assert abs(fit.gravity - 9.80665) < 0.01


def test_a_log_without_still_holds_is_refused() -> None:
    with pytest.raises(CalibrationError, match="still holds at three or more angles"):
        fit_accel([_segment(simulate("calibration", 10.0, "none", 3))])


def test_the_written_file_is_accepted_by_params(tmp_path, capsys) -> None:
    log = tmp_path / "holds.asc"
    write_log(simulate("calibration-holds", 90.0, "none", 4), log, truth=False)  # holds at -30, -10, 10
    out = tmp_path / "accel.toml"
    rc = main(["calibrate", str(log), "-o", str(out), "--fit", "accel"])
    assert rc == 0, capsys.readouterr().err
    a = load_settings(params=out).estimation.accel
    assert a.calibrated
    assert abs(a.offset_x - AccelSpec().bias_x_ms2) < 0.001 and abs(a.offset_y - AccelSpec().bias_y_ms2) < 0.002
    assert 0 < a.offset_x_sigma < 0.001
    assert main(["process", str(log), "-o", str(tmp_path / "o.log"), "--params", str(out), "-q"]) == 0
