"""The output schedule: exact multiples of the period, no drift, no bunching."""

import math
import random

import pytest

from tiltcan.pipeline.schedule import OutputSchedule


def test_due_times_do_not_drift():
    """After 100,000 cycles at a wall-clock-sized t0 the due time is t0 + k * period to
    the last bit; adding the period each cycle would be off by more than a microsecond."""
    t0, period, n = 1_700_000_000.0, 0.01, 100_000
    s = OutputSchedule({"A": period})
    s.start(t0)
    accumulated = t0
    for _ in range(n):
        (t, _name), = s.take_due(s.next_due())
        accumulated += period
    assert s.next_due() == t0 + n * period
    assert abs(accumulated - (t0 + n * period)) > 1e-6  # what repeated addition would have cost


def test_coinciding_cycles_are_due_together_and_in_order():
    s = OutputSchedule({"E": 0.01, "A": 0.02, "D": 0.1})
    s.start(0.0)
    assert [n for _, n in s.take_due(0.0)] == ["A", "D", "E"]  # sorted by time, then name
    assert [n for _, n in s.take_due(0.01)] == ["E"]
    assert sorted(n for _, n in s.take_due(0.02)) == ["A", "E"]


def test_messages_due_together_come_out_by_priority_then_name():
    s = OutputSchedule({"E": 0.01, "A": 0.02, "D": 0.1, "B": 0.1}, priority={"E": 0x200, "A": 0x210, "D": 0x220, "B": 0x220})
    s.start(5.0)
    assert [n for _, n in s.take_due(5.0)] == ["E", "A", "B", "D"]
    for k in range(1, 10):
        s.take_due(5.0 + 0.01 * k + 1e-9)
    # 10 x 0.01 and 1 x 0.1 need not be the same double: still one instant, in priority order
    assert [n for _, n in s.take_due(5.1 + 1e-9)] == ["E", "A", "B", "D"]
    # late by more than a period: each message once, the earlier due time first
    out = s.take_due(5.135)
    assert [n for _, n in out] == ["E", "A"] and out[0][0] == pytest.approx(5.11) and out[1][0] == pytest.approx(5.12)


def test_late_by_exactly_whole_periods_skips_to_the_first_due_time_after_now():
    s = OutputSchedule({"E": 0.01})
    s.start(5.0)
    s.take_due(5.0)
    assert s.take_due(5.1) == [(pytest.approx(5.01), "E")]
    assert s.next_due() > 5.1 and s.next_due() == pytest.approx(5.11)


def test_period_change_keeps_the_next_due_time():
    s = OutputSchedule({"E": 0.01})
    s.start(0.0)
    s.take_due(0.0)
    s.set_periods({"E": 0.05})
    assert s.next_due() == 0.01
    s.take_due(0.01)
    assert s.next_due() == 0.01 + 0.05


def test_a_tick_a_hair_before_a_due_time_never_skips_it():
    """Late by several periods, with 'now' a few float steps before the next due time: the
    division by the period can round up there, yet that due time must not be skipped
    (the previous arithmetic skipped it 112 times in 200,000 such ticks)."""
    rng = random.Random(5)
    for _ in range(50000):
        period = rng.choice((0.01, 0.02, 0.1))
        anchor = rng.uniform(0.0, 100.0)
        s = OutputSchedule({"M": period})
        s.start(anchor)
        s.take_due(anchor)
        j = rng.randint(3, 40)
        due_j = anchor + j * period
        now = due_j
        for _ in range(rng.randint(1, 4)):
            now = math.nextafter(now, -math.inf)
        out = s.take_due(now)  # late: sends once, skips to the first due time after now
        assert len(out) == 1
        assert now < s.next_due() <= due_j, (anchor, period, j)
        assert s.skipped == j - 2  # due times 1 .. j-1: the first sent, the others skipped
