"""Helpers for real-clock tests on python-can's virtual bus: a daemon in a thread
and a recorder of its outputs."""

from __future__ import annotations

import itertools
import os
import threading

import can

from tiltcan.config import load_settings
from tiltcan.live.daemon import Daemon

_names = itertools.count()


def channel_name() -> str:
    return f"tiltcan-test-{os.getpid()}-{next(_names)}"


class LiveDaemon:
    """``tiltcan run`` in a thread on a virtual channel (no signal handlers)."""

    def __init__(self, channel: str, **overrides) -> None:
        self.settings = load_settings(overrides={"bus.interface": "virtual", "bus.channel": channel, **overrides})
        self.daemon = Daemon(self.settings, reload=lambda: self.settings)
        self.code: int | None = None
        self.thread = threading.Thread(target=self._run, name="tiltcan-run", daemon=True)

    def _run(self) -> None:
        self.code = self.daemon.run()

    def __enter__(self) -> "LiveDaemon":
        self.thread.start()
        if not self.daemon.ready.wait(10.0):
            raise AssertionError("daemon not ready within 10 s")
        return self

    def __exit__(self, *exc) -> None:
        self.daemon.request_stop()
        self.thread.join(5.0)


class Recorder:
    """Receives frames on a virtual channel in a thread: (wall time, message)."""

    def __init__(self, channel: str, ids: set[int] | None = None) -> None:
        filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in sorted(ids)] if ids else None
        self.bus = can.Bus(interface="virtual", channel=channel, can_filters=filters)
        self.frames: list[can.Message] = []
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="recorder", daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(0.05)
            if msg is not None:
                self.frames.append(msg)

    def __enter__(self) -> "Recorder":
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self.thread.join(2.0)
        self.bus.shutdown()
