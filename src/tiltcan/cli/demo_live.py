"""``tiltcan demo --live``: the simulated rig played in real time through the real daemon.

Three parts share one bus (python-can's in-process ``virtual`` bus, or a SocketCAN
channel such as vcan0): a player sends the simulated sensor frames at their own
times, :class:`~tiltcan.live.daemon.Daemon` (``tiltcan run``'s loop, unchanged)
estimates and sends its outputs, and the monitor (:mod:`tiltcan.monitor`) shows the
bus live with the simulated truth beside TiltAngle, recording every frame it sees.

Time bases: the player stamps each frame ``start_wall + (t - t_first)``, so a live
frame at wall time ``w`` belongs to simulated time ``w - start_wall + t_first``. The
logs left behind are written in the simulated time base, so ``tiltcan evaluate`` and
``canplayer`` work on them directly.
"""

from __future__ import annotations

import copy
import logging
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Sequence

import can

from tiltcan.config import Settings
from tiltcan.errors import TiltcanError
from tiltcan.live.replay import play
from tiltcan.logs import FrameWriter, read_frames
from tiltcan.monitor.loop import Monitor
from tiltcan.monitor.stats import OUTPUT_SENDER, BusStats, Snapshot
from tiltcan.monitor.view import Truth
from tiltcan.sim.simulator import SimResult

LEAD_S = 1.0   # the daemon and the monitor are listening before the first frame is due
TAIL_S = 0.5   # the monitor keeps watching after the last frame
LOG_CHANNEL = "vcan0"  # the interface name written into the logs left behind


@dataclass(frozen=True)
class LiveRun:
    bus_log: Path        # every frame seen on the bus (inputs and outputs), simulated time base
    output_log: Path     # tiltcan's frames only
    daemon_log: Path
    daemon_code: int | None
    frames_sent: int
    max_late_s: float
    snapshot: Snapshot   # the monitor's last view
    early_frames: int    # frames seen before the first sensor frame, not in the logs


def virtual_channel() -> str:
    return f"tiltcan-demo-{os.getpid()}-{time.monotonic_ns()}"


def _daemon_logging(path: Path) -> tuple[logging.Logger, logging.Handler, tuple[bool, int]]:
    """The daemon's log lines go to a file: they must not scroll through the live view."""
    logger = logging.getLogger("tiltcan")
    handler = logging.FileHandler(path, mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    old = (logger.propagate, logger.level)
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    return logger, handler, old


def _shifted_logs(record: Path, bus_log: Path, output_log: Path, offset: float, codec) -> int:
    """Rewrite the monitor's recording into the simulated time base, and tiltcan's frames apart.

    Frames from before the first sensor frame (tiltcan's INIT frames while it waited) would
    have negative timestamps, which candump's format has no room for: they are left out
    and counted (the return value).
    """
    early = 0
    with FrameWriter(bus_log, channel=LOG_CHANNEL) as everything, FrameWriter(output_log, channel=LOG_CHANNEL) as ours:
        for msg in read_frames(record):
            msg.timestamp -= offset
            if msg.timestamp < 0.0:
                early += 1
                continue
            msg.channel = LOG_CHANNEL
            everything.write(msg)
            message = codec.message_by_id(msg.arbitration_id)
            if message is not None and message.senders and message.senders[0] == OUTPUT_SENDER:
                ours.write(msg)
    return early


def run_live(
    result: SimResult,
    frames: Sequence[can.Message],
    settings: Settings,
    out_dir: Path,
    *,
    live: bool | None = None,
    out: IO[str] | None = None,
) -> LiveRun:
    """Play ``frames`` (``result``'s sensor frames) on ``settings.bus`` with the daemon and the monitor running."""
    from tiltcan.live.daemon import Daemon

    if not frames:
        raise TiltcanError("live demo: the simulation produced no frames")
    record = out_dir / "recorded-wall-clock.log"
    daemon_log = out_dir / "daemon.log"
    logger, handler, propagate = _daemon_logging(daemon_log)
    daemon = Daemon(settings)
    stop = threading.Event()
    code: list[int | None] = [None]
    failure: list[BaseException] = []

    def run_daemon() -> None:
        try:
            code[0] = daemon.run()
        except BaseException as exc:  # reported by the main thread, one line
            failure.append(exc)

    t_first = frames[0].timestamp
    duration = frames[-1].timestamp - t_first
    start_wall = time.time() + LEAD_S
    offset = start_wall - t_first  # live wall time - simulated time

    def truth(snap: Snapshot) -> Truth | None:
        t, v = snap.history.get("TiltAngle", ((), ()))
        if not t or v[-1] != v[-1]:
            return None
        angle = float(result.truth_at(t[-1] - offset))
        return Truth(angle, v[-1] - angle)

    monitor = Monitor(settings.bus, duration_s=LEAD_S + duration + TAIL_S, record=record, live=live, out=out,
                      stats=BusStats(), truth=truth, refresh_s=0.5)
    old_switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)  # player, daemon and view share one GIL: switch often
    played: list = []
    player_bus = None
    daemon_thread = threading.Thread(target=run_daemon, name="tiltcan-run", daemon=True)
    try:
        daemon_thread.start()
        monitor.bus.open()  # before the first frame: a virtual bus only delivers to buses already open
        kwargs = {"preserve_timestamps": True} if settings.bus.interface == "virtual" else {}
        player_bus = can.Bus(interface=settings.bus.interface, channel=settings.bus.channel, **kwargs)
        stamped = []
        for msg in frames:
            m = copy.copy(msg)
            m.timestamp = msg.timestamp + offset
            stamped.append(m)

        def run_player() -> None:
            played.append(play(player_bus, stamped, stop=stop, lead_s=max(0.0, start_wall - time.time())))

        player = threading.Thread(target=run_player, name="player", daemon=True)
        player.start()
        restore = monitor.install_signal_handlers()
        try:
            monitor.run(opened=True)
        finally:
            restore()
            stop.set()
            player.join(5.0)
            daemon.request_stop()
            daemon_thread.join(10.0)
    finally:  # however the run ended (a bus that would not open too): no daemon or bus left behind
        stop.set()
        daemon.request_stop()
        if daemon_thread.is_alive():
            daemon_thread.join(10.0)
        monitor.bus.close()
        sys.setswitchinterval(old_switch)
        if player_bus is not None:
            player_bus.shutdown()
        logger.removeHandler(handler)
        handler.close()
        logger.propagate, level = propagate
        logger.setLevel(level)
    if failure:
        raise TiltcanError(f"live demo: the daemon failed: {failure[0]}") from failure[0]
    bus_log, output_log = out_dir / "bus.log", out_dir / "tiltcan.log"
    early = _shifted_logs(record, bus_log, output_log, offset, monitor.stats.codec)
    record.unlink()
    r = played[0] if played else None
    return LiveRun(bus_log, output_log, daemon_log, code[0], r.sent if r else 0, r.max_late_s if r else 0.0,
                   monitor.stats.snapshot(time.monotonic()), early)
