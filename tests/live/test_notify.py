"""sd_notify over a real AF_UNIX datagram socket (path and abstract)."""

from __future__ import annotations

import os
import socket

import pytest

from tiltcan.live.notify import Notifier


def _listener(address) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(address)
    sock.settimeout(2.0)
    return sock


def test_unset_is_a_no_op() -> None:
    n = Notifier({})
    assert not n.enabled
    assert n.ready() is False and n.watchdog() is False and n.stopping() is False
    assert n.watchdog_s is None


def test_path_socket(tmp_path) -> None:
    path = str(tmp_path / "notify")
    with _listener(path) as sock:
        n = Notifier({"NOTIFY_SOCKET": path})
        assert n.ready("OK, rx 0/s")
        assert sock.recv(4096) == b"READY=1\nSTATUS=OK, rx 0/s"
        assert n.watchdog()
        assert sock.recv(4096) == b"WATCHDOG=1"
        n.close()


def test_abstract_socket() -> None:
    name = f"tiltcan-test-{os.getpid()}"
    with _listener(b"\0" + name.encode()) as sock:
        n = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert n.stopping("bye")
        assert sock.recv(4096) == b"STOPPING=1\nSTATUS=bye"


def test_missing_socket_is_harmless(tmp_path, caplog) -> None:
    n = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    assert n.ready() is False
    assert n.ready() is False
    assert sum("sd_notify" in r.message for r in caplog.records) == 1


@pytest.mark.parametrize(
    "env, expected",
    [
        ({"WATCHDOG_USEC": "2000000"}, 1.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}, 1.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}, None),
        ({"WATCHDOG_USEC": "nope"}, None),
        ({}, None),
    ],
)
def test_watchdog_interval(env, expected) -> None:
    assert Notifier(env).watchdog_s == expected
