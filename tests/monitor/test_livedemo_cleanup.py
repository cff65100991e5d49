"""The live demo leaves no daemon thread or bus behind when its setup fails."""

from __future__ import annotations

import threading

import pytest

from tiltcan.config import load_settings
from tiltcan.errors import TiltcanError
from tiltcan.cli.demo_live import run_live, virtual_channel
from tiltcan.monitor import loop
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import iter_frames


def test_a_monitor_bus_that_will_not_open_stops_the_daemon(tmp_path, monkeypatch):
    result = simulate("static", seconds=1.0, seed=3)
    settings = load_settings(overrides={"bus.interface": "virtual", "bus.channel": virtual_channel()})

    real_open = loop.BusManager.open

    def refuse(self):  # the monitor's bus (opened on the main thread); the daemon's opens as usual
        if threading.current_thread() is threading.main_thread():
            raise TiltcanError("cannot open CAN bus (injected)")
        return real_open(self)

    monkeypatch.setattr(loop.BusManager, "open", refuse)
    with pytest.raises(TiltcanError, match="injected"):
        run_live(result, list(iter_frames(result)), settings, tmp_path, live=False)
    assert not [t for t in threading.enumerate() if t.name == "tiltcan-run" and t.is_alive()]
