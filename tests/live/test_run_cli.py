"""``tiltcan run`` as a process: sd_notify, SIGTERM, SIGHUP, user errors.

The daemon runs on python-can's ``virtual`` interface (in-process bus: no frames
from outside, but the loop, signals and notifications are the real ones). Waits are
for events with deadlines, never fixed sleeps.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

START_TIMEOUT = 30.0


class Service:
    def __init__(self, tmp_path: Path, config_text: str = "") -> None:
        self.config = tmp_path / "tiltcan.toml"
        self.config.write_text(config_text)
        self.sock_path = str(tmp_path / "notify.sock")
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.sock_path)
        self.stderr_path = tmp_path / "stderr.txt"
        env = dict(os.environ, NOTIFY_SOCKET=self.sock_path, WATCHDOG_USEC="1000000")
        env.pop("JOURNAL_STREAM", None)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tiltcan", "run", "--interface", "virtual", "--channel", f"t{os.getpid()}",
             "--config", str(self.config)],
            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=open(self.stderr_path, "w"),
        )
        self.notes: list[str] = []

    def wait_for(self, line: str, timeout: float = 5.0) -> None:
        deadline = time.monotonic() + timeout
        while line not in self.notes:
            left = deadline - time.monotonic()
            if self.proc.poll() is not None:
                left = min(left, 0.2)  # drain what it sent before it exited
                if left <= 0 or not self._drain():
                    raise AssertionError(f"no {line!r} (got {self.notes}); exited; stderr:\n{self.stderr()}")
                continue
            if left <= 0:
                raise AssertionError(f"no {line!r} (got {self.notes}); stderr:\n{self.stderr()}")
            self.sock.settimeout(left)
            try:
                self.notes += self.sock.recv(4096).decode().split("\n")
            except TimeoutError:
                pass

    def _drain(self) -> bool:
        self.sock.settimeout(0.05)
        try:
            self.notes += self.sock.recv(4096).decode().split("\n")
        except TimeoutError:
            return False
        return True

    def wait_log(self, text: str, timeout: float = 5.0) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.stderr():
            if time.monotonic() > deadline:
                raise AssertionError(f"no {text!r} in stderr:\n{self.stderr()}")
            self.wait_notes(0.05)

    def wait_notes(self, seconds: float) -> None:
        self.sock.settimeout(seconds)
        try:
            self.notes += self.sock.recv(4096).decode().split("\n")
        except TimeoutError:
            pass

    def stderr(self) -> str:
        return self.stderr_path.read_text()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.sock.close()


@pytest.fixture
def service(tmp_path):
    started: list[Service] = []

    def start(config_text: str = "") -> Service:
        s = Service(tmp_path, config_text)
        started.append(s)
        s.wait_for("READY=1", START_TIMEOUT)
        return s

    yield start
    for s in started:
        s.close()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_stop_signal_exits_0_within_1s(service, sig) -> None:
    s = service()
    s.wait_for("WATCHDOG=1")
    assert any(n.startswith("STATUS=") for n in s.notes)
    t0 = time.monotonic()
    s.proc.send_signal(sig)
    rc = s.proc.wait(timeout=5)
    elapsed = time.monotonic() - t0
    assert rc == 0, s.stderr()
    assert elapsed < 1.0
    s.wait_for("STOPPING=1", 1.0)
    assert "Traceback" not in s.stderr()


def test_sighup_reloads_and_a_bad_reload_keeps_the_old_config(service) -> None:
    s = service("[daemon]\nlog_level = \"info\"\n")
    s.config.write_text("[daemon]\nlog_level = \"debug\"\n[estimation]\nprimary = \"alg2\"\n")
    s.proc.send_signal(signal.SIGHUP)
    s.wait_log("reloaded configuration")
    s.wait_for("RELOADING=1")
    s.config.write_text("[daemon]\nlog_level = \"loud\"\n")
    s.proc.send_signal(signal.SIGHUP)
    s.wait_log("reload failed, keeping the running configuration")
    assert "'daemon.log_level'" in s.stderr()
    s.config.write_text("this is = = not toml")
    s.proc.send_signal(signal.SIGHUP)
    s.wait_log("not valid TOML")
    assert s.proc.poll() is None  # still running, on the old configuration
    s.proc.send_signal(signal.SIGTERM)
    assert s.proc.wait(timeout=5) == 0
    assert "Traceback" not in s.stderr()


def _run(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tiltcan", "run", *args], capture_output=True, text=True,
                          timeout=60, env=env)


def test_bad_config_is_one_line_and_exit_2(tmp_path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[daemon]\noverrun_ms = -1\n")
    r = _run("--interface", "virtual", "--config", str(cfg))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "daemon.overrun_ms" in r.stderr
    assert "Traceback" not in r.stderr


def test_unknown_interface_is_one_line_and_exit_1() -> None:
    r = _run("--interface", "nosuchbus", "--channel", "x")
    assert r.returncode == 1
    assert "cannot open CAN bus nosuchbus:x" in r.stderr and "Traceback" not in r.stderr


def test_journal_format_when_journal_stream_names_stderr(tmp_path) -> None:
    err = tmp_path / "err.txt"
    with open(err, "w") as fh:
        st = os.fstat(fh.fileno())
        env = dict(os.environ, JOURNAL_STREAM=f"{st.st_dev}:{st.st_ino}")
        subprocess.run([sys.executable, "-m", "tiltcan", "run", "--interface", "nosuchbus"], stderr=fh, env=env,
                       timeout=60)
    text = err.read_text()
    # the CLI's one-line error is plain; log records (if any) carry a priority, no time
    for line in text.splitlines():
        assert not line[:4].isdigit(), line
