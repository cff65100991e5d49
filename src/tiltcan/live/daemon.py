"""The live loop: bus in, pipeline, fixed-rate outputs, systemd integration.

One thread. Each turn sleeps until the next output deadline, handles the frames
received meanwhile, runs the tick and sends its frames. Frames' kernel timestamps
are mapped into the monotonic time base the scheduler uses
(:class:`~tiltcan.live.clock.TimeBase`), so the pipeline sees one clock. Bus faults are the :class:`BusManager`'s; anything
unexpected is logged (rate-limited), counted, and survived, unless every turn has
failed for ``daemon.fatal_after_s``, when :meth:`Daemon.run` returns 1.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import logging
import signal
import threading
from itertools import islice
from pathlib import Path
from typing import Any, Callable, Iterable

import can

from tiltcan.config import Settings
from tiltcan.errors import TiltcanError
from tiltcan.live.busio import BusFactory, BusManager, SendResult, default_factory, error_classes
from tiltcan.live.clock import Clock, SystemClock, TimeBase
from tiltcan.live.load import LoadMeter
from tiltcan.live.logsetup import RateLimiter, set_level
from tiltcan.live.notify import Notifier
from tiltcan.live.scheduler import Scheduler
from tiltcan.live.status import LiveCounters, status_line, status_name

log = logging.getLogger(__name__)

ERROR_PAUSE_S = 0.005  # after an unexpected error, so a failing turn cannot spin
CATCH_UP = 4.0  # a late wake-up's budget grows with the time since the last one, to this many budgets
TICK_S = 0.010  # the budget is per this much time (TiltEstimate's cycle)
READ_BATCHES = 8  # a wake-up reads at most this many budgets' worth of frames (the rest stay queued)


class Daemon:
    """``tiltcan run`` without the command line: build it, then :meth:`run`.

    ``reload`` loads fresh settings for SIGHUP (raising :class:`TiltcanError` when
    they are invalid). ``pipeline``, ``clock``, ``bus_factory`` and ``notifier`` are
    injectable for tests.
    """

    def __init__(
        self,
        settings: Settings,
        reload: Callable[[], Settings] | None = None,
        *,
        pipeline: Any = None,
        clock: Clock | None = None,
        bus_factory: BusFactory = default_factory,
        notifier: Notifier | None = None,
        state_path: Path | None = None,
    ) -> None:
        # No WATCHDOG=1 before READY=1: systemd activates the watchdog once start-up is
        # complete, but an early ping arms it at once, and the rest of start-up (imports,
        # the DBC, opening the bus) may then exceed WatchdogSec on a slow CPU. Start-up is
        # bounded by TimeoutStartSec; the loop pings from its first turn on.
        self.notifier = notifier or Notifier()
        from tiltcan.live.supervision import live_io

        # live supervision's state is saved by a thread (its fits run in slices after the ticks)
        supervision_io, self._state_saver = live_io(state_path)
        if pipeline is None:
            from tiltcan.pipeline import Pipeline

            pipeline = Pipeline(settings, supervision=supervision_io, profile_store=profile_store(settings, state_path))
        self.settings = settings
        self._reload_fn = reload
        self.pipeline = pipeline
        self.clock = clock or SystemClock()
        self.timebase = TimeBase(self.clock)
        d = settings.daemon
        self.input_ids = frozenset(pipeline.input_ids)
        self.extended_inputs = pipeline.extended_inputs  # J1939 / 29-bit vehicle messages in the map
        profiles = getattr(pipeline, "profiles", None)
        self.bus = BusManager(settings.bus, pipeline.kernel_filters, self.clock, d.reconnect_min_s, d.reconnect_max_s,
                              bus_factory, profiles.filters if profiles is not None else ())
        self.scheduler = Scheduler(pipeline, self.clock, d.overrun_ms / 1000.0, d.pre_drain_ms / 1000.0)
        self.counters = LiveCounters()
        self.load = LoadMeter()
        self._last_drain = -math.inf
        self.scheduler.late = self.load.late
        self._limiter = RateLimiter(d.error_log_interval_s, self.clock.monotonic)
        self._stop = threading.Event()
        self._reload = threading.Event()
        self.exit_reason = ""
        self._reported_reasons: dict[str, int] = {}
        self.ready = threading.Event()  # set once READY=1 would be sent (tests wait on it)
        self.pipeline_profiles = profiles

    # -- control (signal handlers and tests) --------------------------------------
    def request_stop(self) -> None:
        self._stop.set()

    def request_reload(self) -> None:
        self._reload.set()

    def install_signal_handlers(self) -> Callable[[], None]:
        """SIGTERM/SIGINT stop, SIGHUP reloads; returns a function restoring the old ones."""
        old = {}

        def stop(signum: int, frame: object) -> None:
            self._stop.set()

        def hup(signum: int, frame: object) -> None:
            self._reload.set()

        for sig, handler in ((signal.SIGTERM, stop), (signal.SIGINT, stop), (signal.SIGHUP, hup)):
            old[sig] = signal.signal(sig, handler)

        def restore() -> None:
            for sig, handler in old.items():
                signal.signal(sig, handler)

        return restore

    # -- the loop -----------------------------------------------------------------
    def run(self) -> int:
        """Open the bus (raises BusError if it cannot), loop until stopped.

        Returns 0 after SIGTERM/SIGINT or :meth:`request_stop`, 1 after a persistent failure.
        """
        self.bus.open()
        if self.bus.raw is not None and isinstance(self.clock, SystemClock):
            self.clock.use_absolute_sleep()  # no clock reads around each sleep (see SystemClock)
        # Everything built so far (modules, the DBC, settings) lives as long as the process:
        # freezing it keeps the collector's full passes off it, so none of them pauses a
        # tick for as long as a full pass over everything takes (17 ms for the ~50,000
        # objects of benchmarks/bench_live.py on this machine).
        gc.collect()
        gc.freeze()
        clock = self.clock
        now = clock.monotonic()
        self._next_status = now
        self._next_watchdog = now
        last_clean = now
        code = 0
        try:
            while not self._stop.is_set():
                try:
                    self._turn()
                    now = self.scheduler.now  # this wake-up's clock read
                    last_clean = now
                except Exception as exc:  # the loop must survive anything; logged and counted
                    now = clock.monotonic()
                    self._unexpected(exc)
                    if now - last_clean >= self.settings.daemon.fatal_after_s:
                        self.exit_reason = f"every loop turn failed for {now - last_clean:.1f} s, last: {exc!r}"
                        log.error("giving up: %s", self.exit_reason)
                        code = 1
                        break
                    clock.sleep_until(now + ERROR_PAUSE_S)
                if not self.ready.is_set() and self.scheduler.started:
                    self.notifier.ready(status_line(self))
                    self.ready.set()
                    log.info("running, outputs on their DBC cycle times, status %s", _status_name(self.pipeline))
                if self._reload.is_set():
                    self._reload.clear()
                    self.reload()
                self._housekeeping(now)
        finally:
            gc.unfreeze()  # back to the oldest generation (callers running the daemon in-process)
            supervisor = getattr(self.pipeline, "supervisor", None)
            if supervisor is not None:
                supervisor.close()
            if self._state_saver is not None:
                self._state_saver.close()
            self.notifier.stopping(self.exit_reason or "stopping")
            self.bus.close()
            self.notifier.close()
        if code == 0:
            c = self.counters
            # what reached the socket: with the kernel filters a car's other frames never do
            log.info("stopped: %d input frames received, %d frames ignored, %d error frames", c.rx, c.ignored,
                     c.error_frames)
        return code

    def _turn(self) -> None:
        frames = iter(self.scheduler.step(self._drain))
        # the tick's own frames in one sendmmsg (SocketCAN), then the rest of the tick taken:
        # live supervision's slice runs when the last frame has been taken, so after the send
        n = getattr(self.pipeline, "due_count", None)
        if n is not None and self.scheduler.ticked:
            self._send(list(islice(frames, n)))
        for msg in frames:
            self._send((msg,))

    def _drain(self) -> None:
        """Handle the frames received since the last wake-up, at most
        ``daemon.max_frames_per_wakeup`` of them (up to 4x that after a wake-up late by
        40 ms), the newest, fairly per ID; the rest are shed (see tiltcan.live.load).

        Frames carry kernel receive timestamps, so handling them at the tick instead
        of on arrival changes nothing for the estimators and saves a wake-up per frame.
        """
        now = self.scheduler.now
        self.timebase.set_now(now)
        # a wake-up that comes late (the host stalled us) may catch up on up to CATCH_UP x
        # the budget: frames of a stall are not a flood; work per wake-up stays bounded
        since, self._last_drain = now - self._last_drain, now
        budget = int(self.settings.daemon.max_frames_per_wakeup * min(CATCH_UP, max(1.0, since / TICK_S)))
        got = self.bus.drain(budget, max(1, budget // max(1, len(self.input_ids))), READ_BATCHES * budget)
        load = self.load
        if got.shed:
            load.note_shed(got.shed, now)
            self.pipeline.note_shed(got.shed, got.shed_ids)
            self.counters.drain_limited += 1
        self.pipeline.shedding = load.shedding(now)
        # a flood: read every 2 ms until the next tick, or the socket buffer overflows and the
        # kernel drops frames of every ID alike (a 53,000 frames/s vcan flood fills it in 10 ms)
        self.scheduler.busy = got.read > budget or got.shed > 0
        handle = self._handle
        for msg in got.frames:
            try:
                handle(msg)
            except Exception as exc:  # one bad frame must not cost the turn; logged and counted
                self._unexpected(exc, "handling a frame")
        load.frames_in += got.read
        if self.pipeline_profiles is not None:
            self._send(self.pipeline.take_profile_frames())  # answers (J1939 Requests, SDO) at once

    def _handle(self, msg: can.Message) -> None:
        c = self.counters
        if msg.is_error_frame:
            c.error_frames += 1
            for name in error_classes(msg):
                c.error_classes[name] = c.error_classes.get(name, 0) + 1
            self.pipeline.note_bus_error(msg)
            return
        if (not self.extended_inputs) if msg.is_extended_id else msg.arbitration_id not in self.input_ids:
            profiles = self.pipeline_profiles
            if profiles is not None and profiles.wants(msg):  # J1939 Requests and claims, CANopen NMT/SYNC/SDO
                msg.timestamp = self.timebase.to_monotonic(msg.timestamp)
                self.pipeline.feed(msg)
                return
            c.ignored += 1  # the kernel filters pass only inputs: an unfiltered bus (a test's) does not
            return
        c.rx += 1
        msg.timestamp = self.timebase.to_monotonic(msg.timestamp)
        self.pipeline.feed(msg)  # counts and flags bad frames itself, never raises for them

    def _send(self, frames: Iterable[can.Message]) -> None:
        c = self.counters
        for result in self.bus.send_all(list(frames)):
            if result is SendResult.SENT:
                c.tx += 1
            elif result is SendResult.DROPPED:
                c.tx_dropped += 1
                self.pipeline.note_tx_dropped()
            else:
                c.tx_down += 1

    def _unexpected(self, exc: Exception, where: str = "in the loop") -> None:
        self.counters.loop_errors += 1
        key = f"{where}:{type(exc).__name__}"
        held = self._limiter.allow(key)
        if held is not None:
            more = f" ({held} more since the last report)" if held else ""
            log.error("unexpected error %s, carrying on: %r%s", where, exc, more,
                      exc_info=log.isEnabledFor(logging.DEBUG))

    def _housekeeping(self, now: float) -> None:
        n = self.notifier
        if n.watchdog_s is not None and now >= self._next_watchdog:
            n.watchdog()
            self._next_watchdog = now + n.watchdog_s
        if now >= self._next_status:
            self._next_status = now + self.settings.daemon.status_interval_s
            self.counters.roll(now)
            fig = self.load.roll(now)
            self.pipeline.live_load = (fig.frames_in_per_s, fig.cpu_pct, fig.late_p99_ms)
            self.timebase.update()  # the wall - monotonic offset, once per interval
            self._log_rejections()
            line = status_line(self)
            if self.ready.is_set():
                log.info("status: %s", line)
            if n.enabled:
                n.status(line)
            self.scheduler.take_stats()

    def _log_rejections(self) -> None:
        """Once per status interval at most: which input frames were rejected since the last report, and why."""
        reasons = getattr(self.pipeline, "reasons", None)
        if not reasons:
            return
        last = self._reported_reasons
        new = {why: n - last.get(why, 0) for why, n in reasons.items() if n != last.get(why, 0)}
        if new:
            self._reported_reasons = dict(reasons)
            log.warning("rejected input frames: %s", ", ".join(f"{why} ({n})" for why, n in sorted(new.items())))

    # -- SIGHUP -------------------------------------------------------------------
    def reload(self) -> bool:
        """Reload settings without closing the bus; keeps the old ones if invalid."""
        if self._reload_fn is None:
            log.warning("reload requested but no configuration source; ignored")
            return False
        self.notifier.reloading()
        try:
            new = self._reload_fn()
            if new.bus != self.settings.bus:
                log.warning("reload: [bus] changes (%s) need a restart; keeping %s:%s",
                            _bus_diff(self.settings.bus, new.bus), self.settings.bus.interface, self.settings.bus.channel)
                new = dataclasses.replace(new, bus=self.settings.bus)
            self.pipeline.reload(new)
        except TiltcanError as exc:
            self.counters.reload_failures += 1
            log.error("reload failed, keeping the running configuration: %s", exc)
            self.notifier.ready(status_line(self))
            return False
        self.settings = new
        d = new.daemon
        set_level(d.log_level)
        self.bus.min_s, self.bus.max_s = d.reconnect_min_s, d.reconnect_max_s
        self.scheduler.late_s = d.overrun_ms / 1000.0
        self.scheduler.drain_s = d.pre_drain_ms / 1000.0
        self._limiter.interval_s = d.error_log_interval_s
        ids = frozenset(self.pipeline.input_ids)
        if ids != self.input_ids:
            self.input_ids = ids
            self.bus.set_input_ids(self.pipeline.kernel_filters)
        self.counters.reloads += 1
        log.info("reloaded configuration")
        self.notifier.ready(status_line(self))
        return True


def profile_store(settings: Settings, state_path: Path | None) -> Path | None:
    """Where CANopen's 0x1010 stores: ``profiles.canopen.store_file``, else beside ``--state``."""
    c = settings.profiles.canopen
    if c.store_file:
        return Path(c.store_file)
    if state_path is None:
        return None
    return state_path.parent / f"{settings.bus.channel}.canopen.toml"


def _bus_diff(old: Any, new: Any) -> str:
    parts = []
    for f in dataclasses.fields(old):
        a, b = getattr(old, f.name), getattr(new, f.name)
        if a != b:
            parts.append(f"{f.name} {a!r} -> {b!r}")
    return ", ".join(parts)


def _status_name(pipeline: Any) -> str:
    return status_name(getattr(pipeline, "status", None))
