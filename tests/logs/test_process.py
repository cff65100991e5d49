"""``tiltcan process``: formats, determinism, cycle times, and errors as one line."""

from __future__ import annotations

import statistics
import subprocess
import sys
from pathlib import Path

import can
import cantools
import pytest

from tiltcan.cli import main
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import write_log
from tests.wire.test_e2e import reference_crc

DBC = Path(__file__).resolve().parents[2] / "dbc" / "tiltcan.dbc"


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sim") / "sim.log"
    write_log(simulate("sigmoid-ride", seconds=4.0, seed=3), path)
    return path


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_output_is_byte_identical_across_runs(sim_log, tmp_path, suffix):
    a, b = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
    assert main(["process", str(sim_log), "-o", str(a), "-q"]) == 0
    assert main(["process", str(sim_log), "-o", str(b), "-q"]) == 0
    assert a.stat().st_size > 1000
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_outputs_at_cycle_time_and_e2e_valid_in_every_format(sim_log, tmp_path, suffix):
    out = tmp_path / f"out{suffix}"
    assert main(["process", str(sim_log), "-o", str(out), "-q"]) == 0
    db = cantools.database.load_file(str(DBC))
    frames = list(can.LogReader(str(out)))
    assert frames
    for f in frames:
        assert f.data[0] == reference_crc(f.arbitration_id, bytes(f.data[1:]))
    estimate = db.get_message_by_name("TiltEstimate")
    times = [f.timestamp for f in frames if f.arbitration_id == estimate.frame_id]
    periods = [b - a for a, b in zip(times, times[1:])]
    nominal = estimate.cycle_time / 1000
    assert abs(statistics.median(periods) - nominal) <= 0.01 * nominal
    assert max(abs(p - nominal) for p in periods) <= 0.01 * nominal
    assert len(times) == pytest.approx(4.0 / nominal, abs=2)


def test_output_timestamps_are_in_the_input_time_base(sim_log, tmp_path):
    out = tmp_path / "out.log"
    main(["process", str(sim_log), "-o", str(out), "-q"])
    first_in = next(iter(can.LogReader(str(sim_log)))).timestamp
    first_out = next(iter(can.LogReader(str(out)))).timestamp
    assert 0 <= first_out - first_in < 0.02


def test_bad_frames_are_counted_and_reported_not_fatal(tmp_path, capsys):
    log = tmp_path / "bad.log"
    log.write_text(
        "(1.000000) vcan0 101#0000000000000000\n"   # bad CRC
        "(1.001000) vcan0 101#00\n"                 # wrong DLC
        "(1.002000) vcan0 555#DEADBEEF\n"           # someone else's frame
    )
    assert main(["process", str(log), "-o", str(tmp_path / "o.log")]) == 0
    err = capsys.readouterr().err
    assert "gyro: bad CRC" in err and "gyro: DLC 1" in err
    assert "e2e_errors" in err and "ignored_frames" in err


@pytest.mark.parametrize("args, message", [
    (["process", "/nonexistent/in.log", "-o", "out.log"], "input log /nonexistent/in.log: no such file"),
    (["process", "IN.xyz", "-o", "out.log"], "unknown log format '.xyz'"),
    (["process", "IN.log", "-o", "/nonexistent/dir/out.log"], "folder /nonexistent/dir does not exist"),
    (["process", "IN.log", "-o", "out.log", "--config", "/nonexistent.toml"], "config file /nonexistent.toml: no such file"),
    (["process", "IN.log", "-o", "out.log", "--set", "estimation.primary=magic"], "'estimation.primary' is 'magic'"),
])
def test_errors_are_one_line_without_traceback(tmp_path, args, message):
    (tmp_path / "IN.log").write_text("(1.0) vcan0 101#0000000000000000\n")
    proc = subprocess.run([sys.executable, "-m", "tiltcan", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr


def test_corrupt_log_is_a_clear_error(tmp_path):
    log = tmp_path / "corrupt.blf"
    log.write_bytes(b"LOGG" + bytes(range(200)))
    proc = subprocess.run([sys.executable, "-m", "tiltcan", "process", str(log), "-o", str(tmp_path / "o.log")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert str(log) in proc.stderr
