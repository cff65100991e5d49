"""The floor's stall model (tests/vcan/floor.py) on hand-made frame times: no guest needed."""

from __future__ import annotations

import numpy as np
import pytest

from .floor import FLOOR_ID, Floor
from .frames import Frame


def _floor(times) -> Floor:
    return Floor.from_frames([Frame(t, "vcan0", FLOOR_ID, b"") for t in times]
                             + [Frame(0.5, "vcan0", 0x200, b"")])  # another ID: not the floor's


# 10.2 ms apart from 0 to 1 s, but a 120 ms hole after the frame at 0.306 s
STEADY = list(np.arange(0.0, 0.3061, 0.0102))
TIMES = STEADY + list(np.arange(STEADY[-1] + 0.120, 1.0, 0.0102))


def test_a_stall_is_the_gap_longer_than_the_median_plus_slack():
    f = _floor(TIMES)
    assert f.median == pytest.approx(0.0102)
    (s0, s1), = f.stalls
    assert s0 == pytest.approx(STEADY[-1]) and s1 - s0 == pytest.approx(0.120)
    # 4.9 ms late is jitter, not a stall
    assert not _floor([0.0, 0.0102, 0.0204, 0.0355, 0.0457, 0.0559]).stalls


def test_excused_overlaps_the_stall_and_its_recovery():
    f = _floor(TIMES)
    s0, s1 = f.stalls[0]
    assert f.excused(s0 + 0.01, s0 + 0.02)
    assert not f.excused(s0 - 0.05, s0 - 0.01)
    assert not f.excused(s1 + 0.02, s1 + 0.03)
    assert f.excused(s1 + 0.02, s1 + 0.03, after=0.05)
    assert f.excused(-0.1, 0.05)  # before the floor's record: unknown, so never judged


def test_masks_and_stalled_time():
    f = _floor(TIMES)
    s0, s1 = f.stalls[0]
    ts = np.array([0.1, s0 + 0.05, s1 + 0.01, 0.9])
    assert f.mask(ts, after=0.02).tolist() == [True, False, False, True]
    assert f.periods_mask(ts).tolist() == [False, False, True]
    assert f.stalled_s(0.0, 0.9) == pytest.approx(0.120)
    assert f.stalled_s(0.0, 0.9, after=0.03) == pytest.approx(0.150)
    assert f.stalled_s(-1.0, 0.9) == pytest.approx(1.120)  # a second outside the record
