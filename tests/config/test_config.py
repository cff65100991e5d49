"""The layered configuration: precedence, validation messages, and the documented file."""

import re
import tomllib
from pathlib import Path

import pytest

from tiltcan.cli import main
from tiltcan.config import describe, load_settings
from tiltcan.config.document import render_toml
from tiltcan.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "config" / "tiltcan.toml"
PARAMS = ROOT / "config" / "params.toml"


def _flatten(table, prefix=""):
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def test_documented_config_is_the_rendering_of_the_defaults():
    """config/tiltcan.toml must be regenerated when a setting changes:
    `tiltcan config --defaults > config/tiltcan.toml`."""
    assert DOC.read_text() == render_toml()


def test_documented_config_lists_every_setting_with_its_default_and_a_comment():
    documented = dict(_flatten(tomllib.loads(DOC.read_text())))
    assert set(documented) == {row[0] for row in describe()}
    for key, default, unit, doc in describe():
        assert documented[key] == (list(default) if isinstance(default, tuple) else default), key
    lines = DOC.read_text().splitlines()
    for i, line in enumerate(lines):
        if re.match(r"^[a-z_0-9]+ = ", line):
            assert lines[i - 1].startswith("#"), f"line {i + 1} '{line}' has no comment"


def test_config_command_shows_the_merged_layers(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text("[bus]\nchannel = 'vcan3'\n")
    assert main(["config", "--config", str(config), "--set", "estimation.primary=alg2"]) == 0
    shown = tomllib.loads(capsys.readouterr().out)
    assert shown["bus"]["channel"] == "vcan3" and shown["estimation"]["primary"] == "alg2"
    assert load_settings(overrides=dict(_flatten(shown))) == load_settings(config, None, {"estimation.primary": "alg2"})


def test_shipped_files_load():
    assert load_settings(DOC, PARAMS).estimation.pendulum.damping == 0.02


def test_precedence_defaults_file_params_flags(tmp_path):
    config = tmp_path / "c.toml"
    config.write_text('[estimation]\nprimary = "alg1"\n[estimation.pendulum]\ndamping = 0.5\ninertia = 0.1\n')
    params = tmp_path / "p.toml"
    params.write_text("[meta]\nfrom = 'test'\n[estimation.pendulum]\ndamping = 0.25\n")
    s = load_settings(config, params, {"estimation.pendulum.inertia": 0.05, "bus.channel": None})
    assert s.estimation.primary == "alg1"          # file over default
    assert s.estimation.pendulum.damping == 0.25   # params over file
    assert s.estimation.pendulum.inertia == 0.05   # flag over file
    assert s.bus.channel == "can0"                 # unset flag leaves the default
    with pytest.raises(AttributeError):
        s.bus.channel = "x"  # frozen


@pytest.mark.parametrize("text, message", [
    ("[bus]\nchanel = 'x'\n", r"unknown key 'bus.chanel' \(allowed here: channel, interface, rcvbuf_bytes\)"),
    ("[estimation.kalman]\nmeasurement = 'gps'\n", r"'estimation.kalman.measurement' is 'gps'; allowed: accel, pendulum"),
    ("[estimation.differentiator]\nwindow = 1\n", r"'estimation.differentiator.window' is 1 samples; must be >= 2"),
    ("[estimation.kalman]\nmeasurement_noise = 0\n", r"measurement_noise' is 0.0 deg; must be > 0.0"),
    ("[inputs.gyro]\ne2e = 'yes'\n", r"'inputs.gyro.e2e' must be true or false"),
    ("bus = 3\n", r"'bus' must be a table"),
    ("[estimation.pendulum]\ndamping = nan\n", r"must be finite"),
    ("[bus\n", r"not valid TOML"),
])
def test_errors_name_the_file_and_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_settings(path)
    assert str(path) in str(info.value)


def test_params_file_may_not_set_other_tables(tmp_path):
    params = tmp_path / "p.toml"
    params.write_text("[bus]\nchannel = 'vcan9'\n")
    with pytest.raises(ConfigError, match="'bus' cannot be set in a params file"):
        load_settings(params=params)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_settings(tmp_path / "absent.toml")
