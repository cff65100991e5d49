"""Fixtures of the systemd tier: a UML guest booted into real systemd, with tiltcan installed
as a user would (venv at /opt/tiltcan made from Debian's python3, config at /etc/tiltcan)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from ..vcan import canenv
from ..vcan.conftest import open_env

REPO = canenv.REPO
INSTALL_INPUTS = ("pyproject.toml", "hatch_build.py", "src", "dbc", "config")


def _tree_hash() -> str:
    h = hashlib.sha256()
    for top in INSTALL_INPUTS:
        p = REPO / top
        files = [p] if p.is_file() else sorted(f for f in p.rglob("*") if f.is_file()  # sources, not builds
                                                and "__pycache__" not in f.parts and f.suffix != ".so")
        for f in files:
            h.update(str(f.relative_to(REPO)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def opt_tiltcan_venv() -> Path:
    """A venv for /opt/tiltcan: `python3 -m venv` + a plain (non-editable) `pip install` of
    this checkout, built on the host (pip in the guest would be slow), cached by source hash.
    Its scripts' #! lines are rewritten to /opt/tiltcan, where the guest mounts it."""
    if not Path(canenv.GUEST_PYTHON).exists():
        raise canenv.CanEnvUnavailable(f"{canenv.GUEST_PYTHON} missing")
    canenv.STATE.mkdir(exist_ok=True)
    final = canenv.STATE / f"opt-tiltcan-{_tree_hash()}"
    if (final / "bin" / "tiltcan").exists():
        return final
    build = canenv.STATE / f"opt-tiltcan-build-{os.getpid()}"
    shutil.rmtree(build, ignore_errors=True)
    subprocess.run([canenv.GUEST_PYTHON, "-m", "venv", str(build)], check=True)
    # the canopen extra: the CANopen profile (issue 22) runs under the unit too
    subprocess.run([str(build / "bin" / "python"), "-m", "pip", "install", "--quiet", f"{REPO}[canopen]"],
                   check=True, env=dict(os.environ, PYTHONDONTWRITEBYTECODE=""))
    old = f"#!{build}/bin/python".encode()
    for script in (build / "bin").iterdir():
        if script.is_file() and not script.is_symlink():
            data = script.read_bytes()
            if data.startswith(old):
                script.write_bytes(b"#!/opt/tiltcan/bin/python" + data[len(old):])
    # venvs of older sources (an hour old: another run may still have one mounted)
    for stale in canenv.STATE.glob("opt-tiltcan-*"):
        if stale != build and time.time() - stale.stat().st_mtime > 3600:
            shutil.rmtree(stale, ignore_errors=True)
    os.rename(build, final)
    return final


@pytest.fixture(scope="module")
def systemd_guest():
    try:
        venv = opt_tiltcan_venv()
    except (canenv.CanEnvUnavailable, subprocess.CalledProcessError) as exc:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true and the systemd tier cannot run: {exc}", pytrace=False)
        pytest.skip(f"cannot build /opt/tiltcan: {exc}")

    def make():
        env = canenv.choose("systemd")
        env.bind(venv, "/opt/tiltcan")
        return env

    env = open_env("systemd", factory=make)
    try:
        yield env
    finally:
        env.close()
