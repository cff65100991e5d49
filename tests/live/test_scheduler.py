"""The scheduler on a fake clock: absolute deadlines, no drift, no bunching."""

from __future__ import annotations

import random

import pytest

from tests.live.fakes import FakeClock, FakePipeline
from tiltcan.live.clock import TimeBase
from tiltcan.live.scheduler import Scheduler


class JitterClock(FakeClock):
    """Sleeps overshoot their deadline by ``jitter()``, like a busy OS."""

    def __init__(self, t0: float, jitter=lambda: 0.0) -> None:
        super().__init__(t0)
        self.jitter = jitter

    def sleep_until(self, deadline: float) -> None:
        if deadline > self.t:
            self.advance_to(deadline + self.jitter())


def _run(sched: Scheduler, clock: JitterClock, until: float, jitter) -> list:
    clock.jitter = jitter
    sent = []
    while clock.t < until:
        for msg in sched.step():
            sent.append((clock.t, msg))
    return sent


def test_first_tick_runs_at_once_and_anchors_the_schedule() -> None:
    clock, p = JitterClock(5.0), FakePipeline()
    sched = Scheduler(p, clock, late_s=0.005)
    drained = []
    out = sched.step(lambda: drained.append(clock.t))
    assert drained == [5.0] and clock.t == 5.0  # no waiting before the first tick
    assert {m.arbitration_id for m in out} == {0x200, 0x220}
    assert sched.next_deadline() == pytest.approx(5.010)
    sched.step(lambda: drained.append(clock.t))
    assert drained == [5.0, 5.010]  # frames are drained at the deadline, before the tick


def test_no_drift_over_100k_ticks_with_jitter() -> None:
    clock, p = JitterClock(0.0), FakePipeline()
    sched = Scheduler(p, clock, late_s=0.005)
    rng = random.Random(1)
    sent = _run(sched, clock, 1000.0, lambda: rng.uniform(0.0, 0.0008))
    fast = [m.timestamp for _, m in sent if m.arbitration_id == 0x200]
    # every cycle sent exactly once, stamped on the grid: no accumulated drift
    assert len(fast) == pytest.approx(100_000, abs=1)
    assert fast[-1] == pytest.approx(0.010 * (len(fast) - 1), abs=1e-6)
    assert sched.total_overruns == 0


def test_late_tick_is_counted_and_not_bunched() -> None:
    clock, p = JitterClock(0.0), FakePipeline()
    sched = Scheduler(p, clock, late_s=0.005)
    sched.step()
    stall = iter([0.0] * 10 + [0.047] + [0.0] * 100)  # one wait overshoots by 47 ms
    sent = _run(sched, clock, 0.5, lambda: next(stall))
    assert sched.total_overruns == 1
    assert p.counters.overruns == 1
    fast = [(t, m.timestamp) for t, m in sent if m.arbitration_id == 0x200]
    # after the stall: one frame, then back on the original grid (no catch-up burst)
    times = [t for t, _ in fast]
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert len(set(times)) == len(times)  # never two of one message at once
    assert 0.040 < max(gaps) < 0.060
    after = times[gaps.index(max(gaps)) + 2:]
    assert after and all(abs(t / 0.010 - round(t / 0.010)) < 1e-6 for t in after)  # back on the grid
    stamps = [ts for _, ts in fast]
    assert all(abs(ts / 0.010 - round(ts / 0.010)) < 1e-6 for ts in stamps)


def test_small_lateness_is_not_an_overrun() -> None:
    clock, p = JitterClock(0.0), FakePipeline()
    sched = Scheduler(p, clock, late_s=0.005)
    _run(sched, clock, 1.0, lambda: 0.004)
    assert sched.total_overruns == 0
    assert sched.take_stats().max_late_s == pytest.approx(0.004)


def test_frames_arriving_during_a_long_drain_keep_their_order() -> None:
    """'now' is sampled when a drain starts; a frame stamped 5 ms into a slow drain is
    newer than that 'now', not from the future: it keeps its own time, after the frame
    of the same sensor read just before it."""
    clock = FakeClock(10.0)
    tb = TimeBase(clock)  # now = 10.000
    clock.advance_to(10.0015)
    a = tb.to_monotonic(clock.wall())  # within the 2 ms tolerance: its own time
    clock.advance_to(10.0065)  # the drain is slow (a first-frame import, a loaded guest)
    b = tb.to_monotonic(clock.wall())
    assert a == pytest.approx(10.0015)
    assert b == pytest.approx(10.0065) and b > a
    assert tb.fixups == 0


def test_timebase_maps_wall_stamps_and_survives_steps() -> None:
    clock = FakeClock(10.0)
    tb = TimeBase(clock)
    assert tb.to_monotonic(clock.wall() - 0.003) == pytest.approx(9.997)
    clock.wall_offset += 3600.0  # wall clock stepped forward an hour
    clock.advance_to(10.5)
    tb.update()
    assert tb.to_monotonic(clock.wall() - 0.001) == pytest.approx(10.499)
    # a frame stamped before the step but read after it: receive time, counted
    assert tb.to_monotonic(10.4 + clock.wall_offset - 3600.0) == pytest.approx(10.5)
    assert tb.fixups == 1
    clock.wall_offset -= 7200.0  # and back
    tb.update()
    assert tb.to_monotonic(clock.wall()) == pytest.approx(10.5)
    assert tb.fixups == 1


def test_pre_drain_before_long_waits_and_a_drain_at_every_deadline() -> None:
    clock, p = JitterClock(0.0), FakePipeline()
    sched = Scheduler(p, clock, late_s=0.005, drain_s=0.001)
    drains: list[float] = []
    ticks: list[float] = []
    while clock.t < 0.2:
        if sched.step(lambda: drains.append(round(clock.t, 9))):
            ticks.append(round(clock.t, 9))
    assert set(ticks) <= set(drains)  # a drain right at each tick's deadline
    early = sorted(set(drains) - set(ticks))
    assert early and all(round((t + 0.001) / 0.010, 6).is_integer() for t in early)  # 1 ms before each
    assert sched.total_overruns == 0
    # without it: one drain per tick, nothing in between
    clock, p = JitterClock(0.0), FakePipeline()
    sched = Scheduler(p, clock, late_s=0.005)
    drains.clear()
    while clock.t < 0.2:
        sched.step(lambda: drains.append(clock.t))
    assert len(drains) == sched.total_ticks


class _ScriptedClock:
    """monotonic() and wall() return queued values: a preemption between reads."""

    def __init__(self, reads):
        self.reads = list(reads)

    def monotonic(self):
        return self.reads.pop(0)[1]

    def wall(self):
        return self.reads.pop(0)[1]

    def sleep_until(self, deadline):
        pass


def test_timebase_ignores_a_sample_torn_by_preemption_but_follows_a_step():
    w0 = 1_700_000_000.0
    clock = _ScriptedClock([
        ("wall", w0 + 10.0), ("mono", 10.0),                        # __init__: offset = w0
        ("mono", 10.0), ("wall", w0 + 10.0), ("mono", 10.0),        # first update: same offset
        ("mono", 11.000), ("wall", w0 + 11.004), ("mono", 11.004),  # 4 ms preempted: ignored
        ("mono", 12.000), ("wall", w0 + 12.0 + 3600.0), ("mono", 12.0001),  # a real step
    ])
    tb = TimeBase(clock)
    assert tb.offset == w0
    tb.update()
    assert tb.offset == w0 and tb.now == 11.004
    assert tb.to_monotonic(w0 + 11.003) == pytest.approx(11.003)  # not shifted by the torn read
    tb.update()
    assert tb.offset == pytest.approx(w0 + 3600.0, abs=1e-4)
