"""``tiltcan simulate`` through its own subparser: defaults, --list, one-line errors with exit 2."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from tiltcan.cli import simulate as cli

REPO = Path(__file__).resolve().parents[2]


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="tiltcan")
    cli.add_subparser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["simulate", *argv])
    return cli._do_simulate(args)


def test_defaults_write_a_log_and_truth(tmp_path: Path) -> None:
    out = tmp_path / "sim.log"
    assert _run(["-o", str(out), "--seconds", "1"]) == 0
    assert out.read_text().count("\n") > 1000
    assert (tmp_path / "sim.log.truth.npz").is_file()


def test_list_names_every_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["--list"]) == 0
    text = capsys.readouterr().out
    for name in ("static", "sigmoid", "sigmoid-ride", "steps", "sine", "chirp", "rider-lean", "faults"):
        assert f"\n{name} " in "\n" + text


def test_example_rig_file_is_accepted(tmp_path: Path) -> None:
    out = tmp_path / "r.blf"
    assert _run(["-o", str(out), "--seconds", "0.5", "--rig", str(REPO / "config" / "rig.toml"), "--quiet"]) == 0
    with np.load(str(out) + ".truth.npz") as truth:
        assert float(truth["rig_mass"]) == 0.060


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--scenario", "nope"], "'nope'"),
        (["--vibration", "earthquake"], "'earthquake'"),
        (["--seconds", "-3"], "seconds"),
        (["--seed", "-1"], "seed"),
    ],
)
def test_bad_arguments_are_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                           argv: list[str], named: str) -> None:
    assert _run(["-o", str(tmp_path / "x.log"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err and "Traceback" not in err


def test_bad_rig_key_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text("[rig]\nmass = 0.05\nlenght = 0.1\n")
    assert _run(["-o", str(tmp_path / "x.log"), "--rig", str(rig)]) == 2
    err = capsys.readouterr().err
    assert "'lenght'" in err and len(err.strip().splitlines()) == 1


def test_unwritable_output_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "no" / "such" / "dir" / "x.log"
    assert _run(["-o", str(target)]) == 2
    assert str(target.parent) in capsys.readouterr().err


def test_a_library_case_by_name_is_the_library_simulation(tmp_path: Path) -> None:
    from tiltcan.sim.library import case_by_name

    out = tmp_path / "hold.log"
    assert _run(["-o", str(out), "--case", "hold/8s@-18/harsh/E/s3", "--seconds", "2", "--quiet"]) == 0
    expected = case_by_name("hold/8s@-18/harsh/E/s3").simulate(seconds=2.0)
    with np.load(str(out) + ".truth.npz") as truth:
        np.testing.assert_allclose(truth["phi_deg"], expected.phi_deg[: truth["phi_deg"].size], atol=1e-9)
    assert abs(expected.phi_deg[0]) < 1e-9  # released along the body


def test_gyro_bias_and_release_options_reach_the_simulation(tmp_path: Path) -> None:
    out = tmp_path / "b.log"
    assert _run(["-o", str(out), "--scenario", "static", "--seconds", "1", "--gyro-bias", "-1.7",
                 "--gyro-bias-walk", "0", "--release", "3,10", "--quiet"]) == 0
    import json

    with np.load(str(out) + ".truth.npz") as truth:
        assert abs(truth["phi_deg"][0] - 3.0) < 1e-9
        gyro = json.loads(str(truth["sensors_json"]))["gyro"]
    assert gyro["bias_dps"] == -1.7 and gyro["bias_walk_dps_per_sqrt_s"] == 0.0


@pytest.mark.parametrize("argv,word", [(["--case", "hold/8s@7.5/none/Q/s1"], "'Q'"),
                                       (["--release", "a,b"], "release")])
def test_bad_case_or_release_is_one_line_with_exit_2(tmp_path: Path, argv, word, capsys) -> None:
    assert _run(["-o", str(tmp_path / "x.log"), *argv]) == 2
    assert word in capsys.readouterr().err
