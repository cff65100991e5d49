"""``tiltcan process LOG [LOG ...]``: parallel jobs, a bad log skipped, JSON, Dask."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tiltcan.cli import main
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import write_log


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> list[Path]:
    d = tmp_path_factory.mktemp("fleet")
    paths = []
    for i, (scenario, suffix) in enumerate([("faults", ".log"), ("sigmoid-ride", ".blf"), ("steps", ".log"),
                                            ("static", ".asc")]):
        p = d / f"log{i}{suffix}"
        write_log(simulate(scenario, seconds=2.5, seed=20 + i), p)
        paths.append(p)
    bad = d / "corrupt.blf"
    bad.write_bytes(b"LOGG" + bytes(range(200)))
    return paths + [bad]


def _one_at_a_time(logs: list[Path], out: Path) -> dict[str, bytes]:
    out.mkdir()
    for p in logs:
        assert main(["process", str(p), "-o", str(out / p.name), "-q", "--engine", "stream"]) == 0
    return {p.name: (out / p.name).read_bytes() for p in logs}


def test_jobs_2_matches_one_at_a_time_and_skips_the_corrupt_log(logs, tmp_path, capsys):
    good = logs[:-1]
    expected = _one_at_a_time(good, tmp_path / "single")
    out = tmp_path / "many"
    rc = main(["process", *map(str, logs), "-o", str(out), "--jobs", "2", "--json"])
    assert rc == 1  # one log failed
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["ok"] == len(good) and summary["failed"] == 1
    failed = [r for r in summary["results"] if not r["ok"]]
    assert failed[0]["input"].endswith("corrupt.blf") and "corrupt.blf" in failed[0]["error"]
    assert "corrupt.blf: skipped" in captured.err
    for name, data in expected.items():
        assert (out / name).read_bytes() == data, name
    assert not (out / "corrupt.blf").exists() or (out / "corrupt.blf").stat().st_size < 200


def test_all_good_exit_0_and_names_kept(logs, tmp_path):
    out = tmp_path / "o"
    assert main(["process", *map(str, logs[:2]), "-o", str(out), "-q", "-j", "1"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in logs[:2])


def test_same_file_name_twice_is_one_clear_line(logs, tmp_path):
    other = tmp_path / "x"
    other.mkdir()
    twin = other / logs[0].name
    twin.write_bytes(logs[0].read_bytes())
    proc = subprocess.run([sys.executable, "-m", "tiltcan", "process", str(logs[0]), str(twin), "-o",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "same file name" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_no_progress_bar_when_stderr_is_not_a_tty(logs, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "tiltcan", "process", *map(str, logs[:2]), "-o",
                           str(tmp_path / "o"), "-j", "2"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0
    assert "\r" not in proc.stderr and "\x1b[" not in proc.stderr  # no live redraws
    assert "2/2 logs processed" in proc.stderr


def test_dask_local_cluster_gives_the_same_outputs(logs, tmp_path):
    distributed = pytest.importorskip("distributed")
    from tiltcan.config import load_settings
    from tiltcan.fleet.dask_jobs import run_dask_on
    from tiltcan.fleet.jobs import output_paths

    out = tmp_path / "dask"
    out.mkdir()
    local = tmp_path / "local"
    local.mkdir()
    names = [str(p) for p in logs]
    settings = load_settings()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        results = run_dask_on(client, list(zip(names, output_paths(names, str(out), True))), settings, "batch")
    assert [r.ok for r in results] == [True] * 4 + [False]
    assert main(["process", *names, "-o", str(local), "-q", "-j", "1"]) == 1
    for p in logs[:-1]:
        assert (out / p.name).read_bytes() == (local / p.name).read_bytes()


def test_fsspec_urls_in_and_out(logs, tmp_path):
    pytest.importorskip("fsspec")
    src = logs[0]
    out = tmp_path / "url"
    out.mkdir()
    assert main(["process", f"file://{src}", f"file://{logs[2]}", "-o", f"file://{out}/", "-q", "-j", "1"]) == 0
    assert main(["process", str(src), "-o", str(tmp_path / "plain.log"), "-q"]) == 0
    assert (out / src.name).read_bytes() == (tmp_path / "plain.log").read_bytes()
    assert (out / logs[2].name).exists()


@pytest.mark.parametrize("extra", [["--json"], ["--dask", "local"]])
def test_state_with_one_log_and_json_or_dask_names_the_flag(logs, tmp_path, capsys, extra):
    rc = main(["process", str(logs[0]), "-o", str(tmp_path / "o.log"), "--state", str(tmp_path / "s.json"), *extra])
    err = capsys.readouterr().err
    assert rc == 2 and f"--state: not with {extra[0]}" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.log").exists() and not (tmp_path / "s.json").exists()


def test_state_with_several_logs_is_refused_before_the_output_folder_is_made(logs, tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["process", *map(str, logs[:2]), "-o", str(out), "--state", str(tmp_path / "s.json")])
    assert rc == 2 and "--state: give one input log" in capsys.readouterr().err
    assert not out.exists()


def test_state_without_supervision_is_refused(logs, tmp_path, capsys):
    rc = main(["process", str(logs[0]), "-o", str(tmp_path / "o.log"), "--state", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "--state: live supervision is off" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.log").exists()


def test_an_unexpected_fault_in_one_log_is_recorded_not_raised(tmp_path, monkeypatch):
    """process_one never lets one log's fault stop the others: a bug is a failed record naming it."""
    from tiltcan.config import load_settings
    from tiltcan.fleet import jobs

    def broken(src, dst, settings, engine):
        raise RuntimeError("boom")

    monkeypatch.setattr(jobs, "run_engine", broken)
    src = tmp_path / "in.log"
    src.write_text("(0.000000) vcan0 100#0000000000000000\n")
    r = jobs.process_one(str(src), str(tmp_path / "out.log"), load_settings())
    assert not r.ok and "RuntimeError: boom" in r.error and str(src) in r.error
