"""Run a command with its stderr on a pseudo-terminal (as in an interactive shell) or on a pipe."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _env(columns: int = 100) -> dict[str, str]:
    env = dict(os.environ)
    env.update({"TERM": "xterm-256color", "COLUMNS": str(columns), "LINES": "40"})
    env.pop("NO_COLOR", None)
    env.pop("CI", None)  # rich treats CI as a non-interactive terminal
    return env


def stderr_on_pty(argv: list[str], timeout: float = 120.0, cwd: Path | None = None,
                  stdout_too: bool = False) -> tuple[int, str, str]:
    """(exit code, stdout, what the terminal received on stderr); ``stdout_too``: stdout on the terminal as well."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave if stdout_too else subprocess.PIPE,
                            stderr=slave, env=_env(), cwd=cwd or REPO)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: every writer of the slave side has closed it
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    out = proc.stdout.read().decode() if proc.stdout is not None else ""
    rc = proc.wait(timeout)
    return rc, out, b"".join(chunks).decode(errors="replace")


def piped(argv: list[str], timeout: float = 120.0, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(argv, stdin=subprocess.DEVNULL, capture_output=True, text=True, env=_env(),
                          cwd=cwd or REPO, timeout=timeout)


def tiltcan(*args: str) -> list[str]:
    return [sys.executable, "-m", "tiltcan", *args]
