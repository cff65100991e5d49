"""Fixtures of the real-bus tier: a CAN environment per test module.

``can_env`` is native vcan when this machine has it (root and a kernel with
vcan), else a User-Mode Linux guest; without either the tests skip with the
reason, and under CI=true that is a failure instead.
"""

from __future__ import annotations

import os

import pytest

from . import canenv


def _unavailable(reason: str):
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI=true and the real-bus tier cannot run: {reason}", pytrace=False)
    pytest.skip(f"no real SocketCAN here: {reason}")


def open_env(kind: str, factory=None) -> canenv.CanEnv:
    """A started CAN environment of ``kind`` ("vcan" or "systemd"), or skip/fail saying why."""
    try:
        env = factory() if factory else canenv.choose(kind)
    except canenv.CanEnvUnavailable as exc:
        _unavailable(str(exc))
    try:
        env.start()  # a guest that exists but does not boot is a failure, never a skip
    except BaseException:
        env.close()
        raise
    return env


@pytest.fixture(scope="module")
def can_env():
    env = open_env("vcan")
    try:
        yield env
    finally:
        env.close()


@pytest.fixture(scope="module")
def shared(can_env):
    """A folder both sides see at the same path (the host's test data for the scripts)."""
    d = can_env.dir / "data"
    d.mkdir(exist_ok=True)
    return d
