"""Graceful overload: what a wake-up sheds, the load figures, and the daemon under a flood."""

from __future__ import annotations

import can
import pytest

from tests.live.fakes import FakeClock, FakeLink
from tests.live.test_daemon_faults import _daemon, _fast_times, _run_until
from tiltcan.live.load import SHED_HOLD_S, LoadMeter, keep_newest, p99


def test_nothing_is_shed_within_the_budget() -> None:
    assert keep_newest([1, 2, 1, 2], budget=8, per_id=2) is None
    assert keep_newest([], budget=8, per_id=2) is None


def test_the_oldest_frames_of_an_id_are_shed_first() -> None:
    ids = [7, 7, 7, 7, 7]
    assert keep_newest(ids, budget=8, per_id=2) == [3, 4]


def test_a_babbling_id_cannot_push_the_others_out() -> None:
    # ID 9 floods; 1 and 2 send one frame each, early in the batch
    ids = [1, 9, 2] + [9] * 20
    kept = keep_newest(ids, budget=6, per_id=3)
    assert kept == [0, 2, 20, 21, 22]  # oldest first, 1 and 2 kept, only the 3 newest of 9


def test_the_total_budget_keeps_the_newest() -> None:
    ids = [1, 2, 3, 4, 1, 2, 3, 4]
    assert keep_newest(ids, budget=4, per_id=2) == [4, 5, 6, 7]


def test_p99_is_the_nearest_rank() -> None:
    assert p99([float(i) for i in range(1, 101)]) == 99.0
    assert p99([5.0]) == 5.0
    assert p99([]) != p99([])  # nan


def test_load_meter_figures_over_an_interval() -> None:
    cpu = iter([10.0, 10.25])
    meter = LoadMeter(cpu=lambda: next(cpu))
    meter.roll(100.0)
    meter.frames_in += 3000
    meter.late.extend([0.001] * 99 + [0.004])
    meter.note_shed(40, 100.5)
    fig = meter.roll(102.0)
    assert fig.frames_in_per_s == pytest.approx(1500.0)
    assert fig.cpu_pct == pytest.approx(12.5)  # 0.25 s of CPU over 2 s
    assert fig.late_p99_ms == pytest.approx(1.0)
    assert (fig.shed, fig.shed_total) == (40, 40)
    assert "in 1500/s, shed 40 (40 total), cpu 12.5%, p99 late 1.00 ms" == fig.text()
    assert meter.shedding(100.5 + SHED_HOLD_S - 0.01) and not meter.shedding(100.5 + SHED_HOLD_S)


def test_a_flood_is_shed_fairly_bounded_per_wakeup_and_the_status_recovers() -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    sensor = [(0.5 + 0.01 * i, 0x100) for i in range(200)]           # 100 Hz, 0.5 .. 2.5 s
    flood = [(1.0 + 0.0001 * i, 0x101) for i in range(5000)]          # 10,000 frames/s for 0.5 s
    for t, cid in sorted(sensor + flood):
        link.schedule(t, can.Message(arbitration_id=cid, data=bytes(8), is_extended_id=False))
    d, p = _daemon(clock, link, max_frames_per_wakeup=40, pre_drain_ms=0.0)
    assert _run_until(d, clock, 3.0) == 0
    fed = [m for m in p.fed]
    # every sensor frame handled: the flood on another ID did not push one out
    assert sum(1 for m in fed if m.arbitration_id == 0x100) == 200
    # each wake-up handled at most its budget, at most budget / 2 IDs of the flood
    flood_fed = sum(1 for m in fed if m.arbitration_id == 0x101)
    assert flood_fed <= 51 * 20  # 50 wake-ups in the flood's half second, 20 each
    assert p.shed == 5000 - flood_fed and p.shed_ids == {0x101}
    assert d.load.shed_total == p.shed
    # DEGRADED (pipeline.shedding) during the flood, and not any more SHED_HOLD_S after it
    during = [s for t, s in p.shedding_seen if 1.05 <= t <= 1.45]
    after = [s for t, s in p.shedding_seen if t >= 1.5 + SHED_HOLD_S + 0.02]
    assert during and all(during) and after and not any(after)
    # the outputs kept their cycle: 10 ms from start to end, none skipped
    times = _fast_times(link)
    assert max(b - a for a, b in zip(times, times[1:])) == pytest.approx(0.010, abs=1e-6)
