"""The live loop on a fake clock and a fake bus: every bus fault, bad luck in the
loop, READY/WATCHDOG/STATUS, and reload. No sleeping: time only moves when the
loop waits."""

from __future__ import annotations

import dataclasses
import logging

import can
import pytest

from tests.live.fakes import FakeClock, FakeLink, FakePipeline
from tiltcan.config import load_settings
from tiltcan.errors import ConfigError
from tiltcan.live.daemon import Daemon
from tiltcan.live.notify import Notifier


class RecordingNotifier(Notifier):
    def __init__(self, clock: FakeClock, watchdog_s: float | None = 1.0) -> None:
        super().__init__({})
        self.clock = clock
        self.watchdog_s = watchdog_s
        self.sent: list[tuple[float, str]] = []

    @property
    def enabled(self) -> bool:
        return True

    def send(self, *assignments: str) -> bool:
        self.sent.extend((self.clock.t, a) for a in assignments)
        return True


def _daemon(clock: FakeClock, link: FakeLink, reload=None, **daemon_overrides) -> tuple[Daemon, FakePipeline]:
    settings = load_settings(overrides={"bus.interface": "fake", **{f"daemon.{k}": v for k, v in daemon_overrides.items()}})
    pipeline = FakePipeline()
    d = Daemon(settings, reload, pipeline=pipeline, clock=clock, bus_factory=link.factory,
               notifier=RecordingNotifier(clock))
    return d, pipeline


def _fast_times(link: FakeLink) -> list[float]:
    return [t for t, m in link.sent if m.arbitration_id == 0x200]


def _run_until(d: Daemon, clock: FakeClock, t_end: float) -> int:
    clock.at(t_end, d.request_stop)
    return d.run()


def test_outputs_flow_from_start_without_sensors() -> None:
    clock = FakeClock(100.0)
    link = FakeLink(clock)
    d, _ = _daemon(clock, link)
    assert _run_until(d, clock, 101.0) == 0
    times = _fast_times(link)
    assert times[0] == 100.0
    assert len(times) == pytest.approx(100, abs=1)
    ready = [t for t, a in d.notifier.sent if a == "READY=1"]
    assert ready == [100.0]  # once the bus is open and the first tick ran
    assert ("STOPPING=1" in [a for _, a in d.notifier.sent])


def test_frames_are_fed_in_the_monotonic_time_base() -> None:
    clock = FakeClock(100.0)
    link = FakeLink(clock)
    for i in range(50):
        link.schedule(100.0 + 0.0013 * i, can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False))
    link.schedule(100.02, can.Message(arbitration_id=0x333, data=bytes(8), is_extended_id=False))  # filtered
    d, p = _daemon(clock, link)
    _run_until(d, clock, 100.2)
    assert [m.timestamp for m in p.fed] == pytest.approx([100.0 + 0.0013 * i for i in range(50)], abs=1e-6)  # epoch floats: 0.24 us steps
    assert d.counters.rx == 50


@pytest.mark.parametrize("fault", ["down", "absent"])
def test_link_loss_resumes_outputs_without_restart(fault: str) -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    clock.at(1.0, lambda: link.set(fault))
    clock.at(4.0, lambda: link.set("up"))
    d, _ = _daemon(clock, link)
    assert _run_until(d, clock, 8.0) == 0
    times = _fast_times(link)
    during = [t for t in times if 1.0 + 1e-9 < t < 4.0]
    after = [t for t in times if t >= 4.0]
    assert during == []
    assert after and after[0] - 4.0 <= 2.0  # resumed within 2 s of the link returning
    assert after[0] - 4.0 <= 1.1            # in fact within one backoff step
    # and back at the full rate, on the original 10 ms grid
    assert len([t for t in after if t < 7.0]) >= 0.99 * (7.0 - after[0]) / 0.010
    assert all(abs(t / 0.010 - round(t / 0.010)) < 1e-6 for t in after)
    # the loop kept ticking while the bus was gone
    assert d.counters.tx_down > 250
    assert d.bus.reopens >= 1


def test_link_flapping_while_down_backs_off() -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    clock.at(0.5, lambda: link.set("down"))
    d, _ = _daemon(clock, link)
    _run_until(d, clock, 10.0)
    # opening a down interface succeeds but faults at once: retries back off to 1 s
    assert 8 <= link.opens <= 15


def test_full_tx_queue_drops_counts_and_never_blocks() -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    clock.at(1.0, lambda: setattr(link, "tx_full", True))
    clock.at(2.0, lambda: setattr(link, "tx_full", False))
    d, p = _daemon(clock, link)
    _run_until(d, clock, 3.0)
    assert p.counters.tx_dropped == d.counters.tx_dropped
    assert 100 <= p.counters.tx_dropped <= 115  # 100 fast + 10 slow frames
    times = _fast_times(link)
    assert len([t for t in times if t > 2.0]) == pytest.approx(100, abs=1)
    assert d.bus.reopens == 0 and link.opens == 1


def test_error_frames_are_counted_by_class() -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    for i in range(5):
        link.schedule(0.1 + 0.01 * i, can.Message(arbitration_id=0x040, is_error_frame=True))  # bus-off
    link.schedule(0.3, can.Message(arbitration_id=0x088, is_error_frame=True))  # protocol + bus-error
    d, p = _daemon(clock, link)
    _run_until(d, clock, 0.5)
    assert p.counters.bus_errors == 6
    assert d.counters.error_classes == {"bus-off": 5, "protocol": 1, "bus-error": 1}


def test_unexpected_errors_are_logged_rate_limited_counted_and_survived(caplog) -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    for i in range(1000):
        link.schedule(0.001 * i, can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=False))
    d, p = _daemon(clock, link)
    p.feed_raises = RuntimeError("boom")
    with caplog.at_level(logging.ERROR, logger="tiltcan.live.daemon"):
        assert _run_until(d, clock, 2.0) == 0
    assert d.counters.loop_errors == 1000
    assert len([r for r in caplog.records if "boom" in r.getMessage()]) == 1
    assert len(_fast_times(link)) == pytest.approx(200, abs=2)  # outputs kept flowing


def test_persistent_failure_exits_non_zero(caplog) -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    d, p = _daemon(clock, link, fatal_after_s=3.0)
    clock.at(1.0, lambda: setattr(p, "tick_raises", RuntimeError("stuck")))
    clock.at(60.0, d.request_stop)
    assert d.run() == 1
    assert 4.0 - 0.01 <= clock.t <= 4.1
    assert "giving up" in caplog.text
    assert any(a.startswith("STATUS=every loop turn failed") for _, a in d.notifier.sent)


def test_watchdog_and_status_come_from_the_loop() -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    d, _ = _daemon(clock, link)
    _run_until(d, clock, 5.0)
    pings = [t for t, a in d.notifier.sent if a == "WATCHDOG=1"]
    sent = [a for _, a in d.notifier.sent]
    # an early ping would arm systemd's watchdog during start-up (docs in daemon.py)
    assert "READY=1" in sent and sent.index("READY=1") < sent.index("WATCHDOG=1")
    assert len(pings) == pytest.approx(5.5, abs=0.5)
    assert all(0.99 <= b - a <= 1.02 for a, b in zip(pings, pings[1:]))
    status = [a for _, a in d.notifier.sent if a.startswith("STATUS=")]
    assert any("tx 110/s" in s and "bus up" in s for s in status)


def test_reload_applies_good_settings_and_keeps_old_on_error(caplog) -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    results = []

    def reload():
        if results:
            raise ConfigError("config file x.toml: unknown key 'daemon.bogus'")
        results.append(1)
        return dataclasses.replace(d.settings, daemon=dataclasses.replace(d.settings.daemon, overrun_ms=7.0, pre_drain_ms=1.5))

    d, p = _daemon(clock, link, reload)
    assert d.scheduler.drain_s == pytest.approx(0.001)  # the default
    clock.at(0.5, d.request_reload)
    clock.at(1.0, d.request_reload)
    _run_until(d, clock, 1.5)
    assert len(p.reloaded) == 1 and d.settings.daemon.overrun_ms == 7.0
    assert d.scheduler.late_s == pytest.approx(0.007)
    assert d.scheduler.drain_s == pytest.approx(0.0015)
    assert d.counters.reloads == 1 and d.counters.reload_failures == 1
    assert "reload failed, keeping the running configuration: config file x.toml: unknown key 'daemon.bogus'" in caplog.text
    assert len(_fast_times(link)) == pytest.approx(150, abs=1)  # the bus stayed open
    assert link.opens == 1


def test_reload_never_switches_the_bus(caplog) -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    d, p = _daemon(clock, link, lambda: dataclasses.replace(d.settings, bus=dataclasses.replace(d.settings.bus, channel="can7")))
    clock.at(0.2, d.request_reload)
    _run_until(d, clock, 0.4)
    assert d.settings.bus.channel == "can0" and p.reloaded[0].bus.channel == "can0"
    assert "need a restart" in caplog.text


def test_wall_clock_steps_do_not_disturb_the_time_base() -> None:
    clock = FakeClock(100.0)
    link = FakeLink(clock)
    for i in range(300):
        link.schedule(100.0 + 0.001 * i, can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=False))
    clock.at(100.1005, lambda: clock.step_wall(+3600.0))  # NTP steps +1 h between two ticks
    clock.at(100.2005, lambda: clock.step_wall(-7200.0))  # and back 2 h
    d, p = _daemon(clock, link)
    _run_until(d, clock, 100.4)
    stamps = [m.timestamp for m in p.fed]
    assert len(stamps) == 300
    assert all(b >= a for a, b in zip(stamps, stamps[1:]))  # never backwards
    # The offset is re-sampled when a stamp shows a step (one in the future, or one before
    # the previous frame's), not at every wake-up: frames stamped before a step and read
    # after it still map with the old offset, i.e. exactly; none needs the receive time.
    assert max(abs(s - (100.0 + 0.001 * i)) for i, s in enumerate(stamps)) < 1e-6
    assert d.timebase.fixups == 0
    assert d.timebase.resamples <= 2 + 2 + 1  # start, the two steps, one status interval
    times = _fast_times(link)
    assert len(times) == pytest.approx(40, abs=1)  # outputs unaffected by the steps


def test_rejected_input_frames_are_logged_with_their_reason_once_per_status_interval(caplog) -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    for i in range(40):  # 2 s of a pendulum frame with 3 bytes instead of 8, every 50 ms
        link.schedule(0.05 * i + 0.001, can.Message(arbitration_id=0x100, data=bytes(3), is_extended_id=False))
    settings = load_settings(overrides={"bus.interface": "fake"})
    d = Daemon(settings, bus_factory=link.factory, clock=clock, notifier=RecordingNotifier(clock))
    with caplog.at_level(logging.WARNING, logger="tiltcan.live.daemon"):
        _run_until(d, clock, 2.5)
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("rejected input frames")]
    assert 2 <= len(lines) <= 3, lines  # one report per second while it lasts, then silence
    assert all("pendulum: DLC 3, PendulumAngle has 8" in line for line in lines), lines
    reported = sum(int(line.rsplit("(", 1)[1].rstrip(")")) for line in lines)
    assert reported == d.pipeline.counters.invalid_frames == 40
