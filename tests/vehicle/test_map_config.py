"""The input map's configuration: errors name the file and the dotted key; a colliding ID is
refused at start-up in ``run``, ``process`` and ``config`` with one line naming both
messages (acceptance 5); the shipped example maps load."""

from __future__ import annotations

from pathlib import Path

import pytest

from tiltcan.cli import main
from tiltcan.config import load_settings
from tiltcan.errors import ConfigError
from tiltcan.vehicle.units import unit_of

ROOT = Path(__file__).resolve().parents[2]
VEHICLES = ROOT / "config" / "vehicles"

SPEED_YAW = """
[vehicle]
dbc = "opendbc:vw_mqb"
[inputs.speed]
message = "ESP_21"
signal = "ESP_v_Signal"
[inputs.yaw]
message = "ESP_02"
signal = "ESP_Gierrate"
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "map.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("argv", [
    ["config"],
    ["process", "{log}", "-o", "{out}", "-q"],
    ["run", "--set", "bus.interface=virtual", "--set", "bus.channel=vm-collide"],
])
def test_colliding_id_refused_in_one_line_naming_both(tmp_path: Path, capsys: pytest.CaptureFixture, argv: list[str]) -> None:
    cfg = _write(tmp_path, SPEED_YAW)  # GyroRate stays at 0x101: ESP_02's ID on this car
    log = tmp_path / "in.log"
    log.write_text("(0.0) vcan0 101#00\n")
    args = [a.format(log=log, out=tmp_path / "out.log") for a in argv] + ["--config", str(cfg)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "GyroRate" in err[0] and "ESP_02" in err[0] and "0x101" in err[0] and str(cfg) in err[0]
    assert not (tmp_path / "out.log").exists()


def test_moving_the_sensor_frame_resolves_the_collision(tmp_path: Path) -> None:
    cfg = _write(tmp_path, SPEED_YAW + "[ids]\nGyroRate = 0x141\n")
    s = load_settings(cfg)
    assert s.ids.GyroRate == 0x141


def test_two_of_tiltcans_own_messages_on_one_id(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"'ids.GyroRate'.*GyroRate \(0x200\) collides with tiltcan's TiltEstimate"):
        load_settings(_write(tmp_path, "[ids]\nGyroRate = 0x200\n"))


@pytest.mark.parametrize("extra,match", [
    ('[inputs.yaw]\nmessage = "ESP_99"\nsignal = "x"\n', r"'inputs.yaw.message'.*no message 'ESP_99'"),
    ('[inputs.yaw]\nmessage = "ESP_02"\nsignal = "Nope"\n', r"'inputs.yaw.signal'.*ESP_02 has no signal 'Nope'"),
    ('[inputs.yaw]\nmessage = "ESP_02"\n', r"'inputs.yaw.signal'.*set the signal"),
    ('[inputs.yaw]\nmessage = "ESP_02"\nsignal = "ESP_Gierrate"\nunit = "km/h"\n', r"'inputs.yaw.unit'.*speed"),
    ('[inputs.yaw]\nmessage = "ESP_02"\nsignal = "ESP_QBit_Gierrate"\n', r"'inputs.yaw.unit'.*not one tiltcan knows"),
    ('[inputs.yaw]\nmessage = "ESP_02"\nsignal = "ESP_Gierrate"\ncheck = "e2e"\n', r"'inputs.yaw.check'.*e2e is tiltcan's own"),
    ('[inputs.yaw]\nmessage = "ESP_02"\nsignal = "ESP_Gierrate"\nsign = 2\n', r"'inputs.yaw.sign' is 2; allowed: 1, -1"),
    ('[inputs.yaw]\nmessage = "ESP_02"\nsignal = "ESP_Gierrate"\ninvalid_raw = ["x"]\n', r"'inputs.yaw.invalid_raw' must be a list"),
    ('[inputs.yaw]\nmessage = "ESP_02"\nsignal = "ESP_Gierrate"\nsource_address = 3\n', r"not a J1939"),
    ('[inputs.yaw]\nmessage = "ESP_02"\nsignal = "ESP_Gierrate"\nquality = "Q"\n', r"'inputs.yaw.quality'.*no signal 'Q'"),
    ('[inputs.yaw]\nmesage = "ESP_02"\n', r"unknown key 'inputs.yaw.mesage'"),
])
def test_bad_map_names_file_and_key(tmp_path: Path, extra: str, match: str) -> None:
    cfg = _write(tmp_path, '[vehicle]\ndbc = "opendbc:vw_mqb"\n[ids]\nGyroRate = 0x141\nVehicleSpeed = 0x105\nYawRate = 0x106\n'
                 .replace("YawRate = 0x106\n", "") + extra)
    with pytest.raises(ConfigError, match=match) as info:
        load_settings(cfg)
    assert str(cfg) in str(info.value)


def test_vehicle_message_without_vehicle_dbc(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"'inputs.speed.message'.*needs \[vehicle\] dbc"):
        load_settings(_write(tmp_path, '[inputs.speed]\nmessage = "ESP_21"\nsignal = "ESP_v_Signal"\n'))


def test_missing_vehicle_dbc_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"'vehicle.dbc'.*no such file"):
        load_settings(_write(tmp_path, f'[vehicle]\ndbc = "{tmp_path / "none.dbc"}"\n'))


@pytest.mark.parametrize("name", ["vw_mqb.toml", "toyota_tss.toml", "j1939.toml"])
def test_shipped_maps_load(name: str) -> None:
    s = load_settings(VEHICLES / name)
    assert s.inputs.speed.message and s.inputs.yaw.message


@pytest.mark.parametrize("text,unit", [
    ("km/h", "km/h"), ("Unit_KiloMeterPerHour", "km/h"), ("mph", "mph"), ("m/s", "m/s"),
    ("deg/s", "deg/s"), ("Unit_DegreOfArcPerSecon", "deg/s"), ("rad/s", "rad/s"), ("g", "g"),
    ("Unit_ForceOfGravi", "g"), ("m/s^2", "m/s^2"), ("m/s2", "m/s^2"), ("Unit_MeterPerSeconSquar", "m/s^2"),
    ("", None), ("Unit_Bar", None), ("%", None),
])
def test_units_from_dbc_strings(text: str, unit: str | None) -> None:
    assert unit_of(text) == unit


def test_dbc_subcommand_writes_the_ids_in_use(tmp_path: Path) -> None:
    import cantools

    out = tmp_path / "inuse.dbc"
    assert main(["dbc", "-o", str(out), "--config", str(VEHICLES / "vw_mqb.toml")]) == 0
    db = cantools.database.load_file(str(out))
    assert db.get_message_by_name("GyroRate").frame_id == 0x141
    assert db.get_message_by_name("TiltEstimate").frame_id == 0x200
    assert main(["dbc", "-o", str(out)]) == 0
    assert cantools.database.load_file(str(out)).get_message_by_name("GyroRate").frame_id == 0x101
