"""Logging for the daemon: stderr, journald-friendly, set up by ``main`` only.

Under systemd (``JOURNAL_STREAM`` names our stderr) each line is prefixed with its
syslog priority (``<3>``, sd-daemon(3)) and carries no timestamp of its own;
journald adds both. On a terminal the lines get a timestamp and the level name.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from typing import IO, Mapping

_PRIORITY = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4, logging.ERROR: 3, logging.CRITICAL: 2}


class JournalFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        prio = _PRIORITY.get(record.levelno, 6)
        text = super().format(record)
        # one journal entry per line, each with its priority
        return "\n".join(f"<{prio}>{line}" for line in text.splitlines() or [""])


def journal_attached(stream: IO[str], environ: Mapping[str, str]) -> bool:
    """True if ``JOURNAL_STREAM`` is set and names ``stream`` (device:inode)."""
    value = environ.get("JOURNAL_STREAM", "")
    if not value:
        return False
    try:
        dev, ino = (int(part) for part in value.split(":"))
        st = os.fstat(stream.fileno())
    except (ValueError, OSError, AttributeError):
        return True  # set but not checkable: trust it
    return (st.st_dev, st.st_ino) == (dev, ino)


def configure_logging(level: str, stream: IO[str] | None = None, environ: Mapping[str, str] | None = None) -> logging.Handler:
    """Install one stderr handler on the root logger at ``level``; returns it."""
    stream = sys.stderr if stream is None else stream
    environ = os.environ if environ is None else environ
    handler = logging.StreamHandler(stream)
    if journal_attached(stream, environ):
        handler.setFormatter(JournalFormatter("%(name)s: %(message)s"))
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    set_level(level)
    return handler


def set_level(level: str) -> None:
    logging.getLogger().setLevel(level.upper())
    # python-can logs every send at debug level; keep it quiet unless asked for
    logging.getLogger("can").setLevel(logging.DEBUG if level == "debug" else logging.WARNING)


class RateLimiter:
    """At most one log line per ``interval_s`` per key; counts what it held back."""

    def __init__(self, interval_s: float, now=time.monotonic) -> None:
        self.interval_s = interval_s
        self._now = now
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def allow(self, key: str) -> int | None:
        """None if suppressed; else the number suppressed since the last allowed line."""
        t = self._now()
        last = self._last.get(key)
        if last is not None and t - last < self.interval_s:
            self._held[key] = self._held.get(key, 0) + 1
            return None
        self._last[key] = t
        return self._held.pop(key, 0)
