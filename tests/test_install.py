"""A plain (non-editable) ``pip install .`` works without the source tree."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_wheel_install_finds_its_dbc_and_config_from_another_directory(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(ROOT)], check=True, env=env, timeout=800)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = subprocess.run(
        [str(py), "-c", "import tiltcan.resources as r; print(r.dbc_path()); print(r.default_config_path())"],
        cwd=work, env=env, capture_output=True, text=True, check=True,
    ).stdout.split()
    # the batch engine's DBC table (generated, keyed by the DBC's hash) ships and matches
    source = subprocess.run([str(py), "-c", "from tiltcan.wire.table import load_table; print(load_table().source)"],
                            cwd=work, env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert source == "generated"
    for path in where:
        assert "site-packages" in path and Path(path).is_file(), path
    tiltcan = venv / "bin" / "tiltcan"
    subprocess.run([str(tiltcan), "simulate", "--seconds", "2", "-o", "sim.log", "--quiet"],
                   cwd=work, env=env, check=True, timeout=120)
    proc = subprocess.run([str(tiltcan), "process", "sim.log", "-o", "out.log", "--config", where[1]],
                          cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = (work / "out.log").read_text().splitlines()
    assert len([ln for ln in lines if " 200#" in ln]) >= 190  # TiltEstimate every 10 ms for 2 s
