"""`tiltcan calibrate` on logs that also carry VehicleSpeed (0x104) and YawRate (0x105), as a
vehicle's bus always does (issue 20): the same fit as without them, and refusals in one line.

The vehicle frames are the `turn` scenario's, merged by timestamp into the calibration log as
the project's before-stop check does (candump -L text, sorted by time)."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest

from tiltcan.cli import main
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import write_log
from tiltcan.sim.sensors import SensorSuite

VEHICLE_IDS = (" 104#", " 105#")


def _with_vehicle_frames(log: Path, tmp: Path, seconds: float) -> Path:
    turn = tmp / "turn.log"
    if not turn.exists():
        write_log(simulate("turn", seconds, "none", 5), turn, truth=False)
    vehicle = [ln for ln in turn.read_text().splitlines() if any(i in ln for i in VEHICLE_IDS)]
    assert len(vehicle) > 10 * seconds  # the scenario sends both at their cycle times
    lines = log.read_text().splitlines() + vehicle
    lines.sort(key=lambda ln: float(ln[1:ln.index(")")]))
    out = tmp / f"{log.stem}-vehicle.log"
    out.write_text("\n".join(lines) + "\n")
    return out


def _fitted(path: Path) -> dict[str, object]:
    doc = tomllib.loads(path.read_text())
    doc.pop("meta")  # provenance: date, the log's name and hash
    return doc


def test_the_same_parameters_with_and_without_vehicle_frames(tmp_path, capsys) -> None:
    log = tmp_path / "cal.log"
    write_log(simulate("calibration", 10.0, "none", 21), log, truth=False)
    merged = _with_vehicle_frames(log, tmp_path, 10.0)
    assert main(["calibrate", str(log), "-o", str(tmp_path / "plain.toml"), "-q"]) == 0
    rc = main(["calibrate", str(merged), "-o", str(tmp_path / "vehicle.toml"), "-q"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "Traceback" not in err
    plain, vehicle = _fitted(tmp_path / "plain.toml"), _fitted(tmp_path / "vehicle.toml")
    assert plain["estimation"]["pendulum"]  # something was fitted
    assert vehicle == plain


@pytest.mark.parametrize("case", ["no PotAngle", "static log"])
def test_refusals_are_one_line_with_vehicle_frames(tmp_path, capsys, case: str) -> None:
    log = tmp_path / "in.log"
    if case == "no PotAngle":
        result = simulate("sigmoid", 4.0, "none", 0, sensors=dataclasses.replace(SensorSuite(), pot=None))
    else:
        result = simulate("static", 6.0, "none", 0)
    write_log(result, log, truth=False)
    merged = _with_vehicle_frames(log, tmp_path, 6.0)
    out = tmp_path / "p.toml"
    rc = main(["calibrate", str(merged), "-o", str(out)])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc != 0
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("tiltcan calibrate: error:") and case in lines[0], lines[0]
    assert not out.exists()
