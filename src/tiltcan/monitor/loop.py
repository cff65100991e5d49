"""The monitor's bus loop: receive every frame (never send), feed the stats, draw.

The bus is the daemon's :class:`~tiltcan.live.busio.BusManager`, so a link that goes
down is reopened with the same backoff and the view says so meanwhile. On a terminal
the view is a rich ``Live``; anywhere else one plain line per second.
"""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import nullcontext
from pathlib import Path
from typing import IO, TYPE_CHECKING, Callable

import can

from tiltcan.live.busio import BusManager
from tiltcan.live.clock import Clock, SystemClock
from tiltcan.live.settings import BusSettings
from tiltcan.monitor.stats import BusStats, Snapshot
from tiltcan.monitor.view import BusLine, Truth, plain_line, render

if TYPE_CHECKING:
    from rich.console import RenderableType

TruthFn = Callable[[Snapshot], "Truth | None"]


def listen_only_factory(settings: BusSettings, filters: list[dict]) -> can.BusABC:
    """Every frame on the bus (the monitor ignores the daemon's receive filters)."""
    kwargs: dict = {}
    if settings.interface == "virtual":
        kwargs["preserve_timestamps"] = True  # a replayed frame keeps the time it was due
    return can.Bus(interface=settings.interface, channel=settings.channel, **kwargs)


class Monitor:
    """``tiltcan monitor`` without the command line; :meth:`run` until ``duration`` or :meth:`stop`."""

    def __init__(
        self,
        bus: BusSettings,
        *,
        duration_s: float | None = None,
        record: Path | None = None,
        live: bool | None = None,
        out: IO[str] | None = None,
        stats: BusStats | None = None,
        clock: Clock | None = None,
        truth: TruthFn | None = None,
        refresh_s: float = 0.25,
        line_s: float = 1.0,
        bus_factory: Callable[[BusSettings, list[dict]], can.BusABC] = listen_only_factory,
    ) -> None:
        self.settings = bus
        self.clock = clock or SystemClock()
        self.out = out if out is not None else sys.stdout
        self.live = self.out.isatty() if live is None else live
        self.stats = stats or BusStats()
        self.duration_s = duration_s
        self.record = record
        self.truth = truth
        self.period_s = refresh_s if self.live else line_s
        self.bus = BusManager(bus, (), self.clock, 0.1, 1.0, bus_factory)
        self._stop = threading.Event()
        self.draws = 0
        self._last_draw = -float("inf")

    def stop(self) -> None:
        self._stop.set()

    def install_signal_handlers(self) -> Callable[[], None]:
        """SIGINT/SIGTERM stop the monitor; returns a function restoring the old handlers."""
        old = {sig: signal.signal(sig, lambda *_: self._stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}

        def restore() -> None:
            for sig, handler in old.items():
                signal.signal(sig, handler)

        return restore

    def bus_line(self, now: float) -> BusLine:
        b = self.bus
        down = None if b.down_since is None else now - b.down_since
        return BusLine(b.name, b.up, b.last_fault if not b.up else "", down,
                       str(self.record) if self.record else "")

    def frame(self, now: float) -> "RenderableType | str":
        snap = self.stats.snapshot(now)
        truth = self.truth(snap) if self.truth else None
        bus = self.bus_line(now)
        return render(snap, bus, truth) if self.live else plain_line(snap, bus, truth)

    def run(self, opened: bool = False) -> int:
        """Open the bus (BusError if it cannot be opened at all; ``opened``: already done) and monitor it."""
        from tiltcan.logs import FrameWriter

        if not opened:
            self.bus.open()
        writer = None
        try:  # from here on the bus is closed however the run ends (a --record that cannot be opened too)
            writer = FrameWriter(self.record, channel=self.settings.channel) if self.record else None
            clock = self.clock
            start = clock.monotonic()
            self.stats.start(start)
            end = None if self.duration_s is None else start + self.duration_s
            next_draw = start
            live_cm = nullcontext()
            if self.live:
                from rich.console import Console
                from rich.live import Live

                live_cm = Live(console=Console(file=self.out), auto_refresh=False, redirect_stderr=False,
                               vertical_overflow="crop")
            with live_cm as live:
                while not self._stop.is_set():
                    now = clock.monotonic()
                    if end is not None and now >= end:
                        break
                    deadline = next_draw if end is None else min(next_draw, end)
                    msg = self.bus.recv(deadline)
                    now = clock.monotonic()
                    if msg is not None:
                        self.stats.feed(msg, now)
                        if writer is not None:
                            writer.write(msg)
                    if now >= next_draw:
                        self._draw(live, now)
                        next_draw += self.period_s
                        if next_draw <= now:
                            next_draw = now + self.period_s
                now = clock.monotonic()
                if live is not None or now - self._last_draw > 0.5 * self.period_s:
                    self._draw(live, now)  # the final state
        finally:
            self.bus.close()
            if writer is not None:
                writer.close()
        return 0

    def _draw(self, live, now: float) -> None:
        self.draws += 1
        self._last_draw = now
        frame = self.frame(now)
        if live is not None:
            live.update(frame, refresh=True)
        else:
            print(frame, file=self.out, flush=True)
