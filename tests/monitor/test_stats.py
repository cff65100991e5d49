"""The monitor's model: statistics over frames, checked against values worked out by hand."""

from __future__ import annotations

import io
import math
from pathlib import Path

import can
import pytest
from rich.console import Console

from tiltcan.monitor.stats import BusStats, group_of, signal_kind
from tiltcan.monitor.view import BusLine, Truth, plain_line, render, sparkline
from tiltcan.wire import Codec

REPO = Path(__file__).resolve().parents[2]
CODEC = Codec()
ESTIMATE = {"TiltAngle": 1.5, "TiltRate": -0.25, "TiltStatus": 0}


def frame(name: str, t: float, counter: int, **signals) -> can.Message:
    msg = CODEC.encode(name, {**(ESTIMATE if name == "TiltEstimate" else {}), **signals}, t, counter=counter)
    return msg


def test_cycle_time_is_the_median_interval_over_the_window():
    stats = BusStats(CODEC, window_s=2.0)
    stamps = [0.000, 0.010, 0.021, 0.030, 0.040]  # intervals 10, 11, 9, 10 ms
    for i, t in enumerate(stamps):
        stats.feed(frame("TiltEstimate", 100 + t, i), now=t)
    row = stats.snapshot(0.05).message("TiltEstimate")
    assert row.frames == 5
    assert row.period_ms == pytest.approx((10.0 + 10.0) / 2)  # intervals 9, 10, 10, 11: median 10
    assert row.max_gap_ms == pytest.approx(11.0)
    assert row.expected_ms == 10.0  # GenMsgCycleTime of 0x200
    assert row.deviation == pytest.approx(0.0, abs=1e-9)
    assert row.rate_hz == pytest.approx(4 / 0.040)  # 4 intervals in 40 ms

    stats.feed(frame("TiltEstimate", 100.540, 5), now=0.54)  # a 500 ms stall: the median holds,
    row = stats.snapshot(0.55).message("TiltEstimate")        # the gap and the rate show it
    assert row.period_ms == pytest.approx(10.0) and row.max_gap_ms == pytest.approx(500.0)
    assert row.rate_hz == pytest.approx(5 / 0.540)
    assert row.age_s == pytest.approx(0.05 - 0.040)


def test_window_forgets_old_frames():
    stats = BusStats(CODEC, window_s=0.1)
    for i in range(20):  # 20 ms periods, then 10 ms ones
        stats.feed(frame("TiltEstimate", 0.02 * i, i % 15), now=0.02 * i)
    for k in range(1, 21):
        stats.feed(frame("TiltEstimate", 0.38 + 0.01 * k, (20 + k) % 15), now=0.38 + 0.01 * k)
    assert stats.snapshot(0.6).message("TiltEstimate").period_ms == pytest.approx(10.0)


def test_e2e_verdicts_crc_counter_gaps_repeats_and_laps():
    stats = BusStats(CODEC)
    t = 0.0
    for c in (0, 1, 2):
        stats.feed(frame("TiltEstimate", t, c), t)
        t += 0.01
    stats.feed(frame("TiltEstimate", t + 0.03, 6), t)        # 3, 4, 5 missing
    t += 0.04
    bad = frame("TiltEstimate", t, 7)
    bad.data[5] ^= 0x10                                        # corrupt payload: CRC fails
    stats.feed(bad, t)
    stats.feed(frame("TiltEstimate", t + 0.01, 8), t)
    stats.feed(frame("TiltEstimate", t + 0.02, 8), t)          # same counter: repeated
    stats.feed(frame("TiltEstimate", t + 0.03 + 0.15, 9), t)   # 16 periods later, counter +1: a lap of 15 lost
    row = stats.snapshot(t).message("TiltEstimate")
    assert row.crc_errors == 1
    assert row.repeated == 1
    # 3 missing, the corrupt frame's counter 7 is never judged (8 after 6 = 1 lost), 15 in the lap
    assert row.lost == 3 + 1 + 15


def test_counter_rates_and_flags():
    stats = BusStats(CODEC, window_s=1.0)
    for i in range(11):  # DiagE2EErrors +2 every 100 ms -> 20/s, DiagFramesLost constant
        stats.feed(frame("TiltDiagA", 0.1 * i, i % 15, DiagE2EErrors=2 * i, DiagFramesLost=7,
                         DiagLoopOverrun=0, DiagPendulumTimeout=1, DiagGyroTimeout=0, DiagAccelTimeout=0,
                         DiagAsinSaturated=0), 0.1 * i)
    snap = stats.snapshot(1.0)
    assert snap.signal("DiagE2EErrors").rate_per_s == pytest.approx(20.0)
    assert snap.signal("DiagFramesLost").rate_per_s == 0.0
    assert snap.signal("DiagPendulumTimeout").kind == "flag" and snap.signal("DiagPendulumTimeout").value == 1
    assert "DiagE2EErrors+20.0/s" in plain_line(snap, BusLine("virtual:x"))


def test_tiltcan_absent_with_only_inputs_and_some_messages_missing():
    stats = BusStats(CODEC)
    stats.feed(CODEC.encode("GyroRate", {"GyroRate": 1.0}, 5.0, counter=0), now=0.0)
    snap = stats.snapshot(0.5)
    assert not snap.tiltcan_present and snap.tiltcan_age_s is None
    assert snap.message("TiltEstimate").frames == 0 and snap.message("GyroRate").frames == 1
    assert snap.signal("TiltAngle").text == "-"
    line = plain_line(snap, BusLine("socketcan:vcan0"))
    assert "tiltcan=absent" in line and "TiltEstimate=" not in line
    console = Console(file=io.StringIO(), width=160, record=True)
    console.print(render(snap, BusLine("socketcan:vcan0")))
    text = console.export_text()
    assert "tiltcan is not running on this bus" in text and "not seen" in text
    stats.feed(frame("TiltEstimate", 5.1, 0), now=0.6)
    assert stats.snapshot(1.5).tiltcan_present
    later = stats.snapshot(2.0)  # 1.4 s without a tiltcan frame
    assert not later.tiltcan_present and later.tiltcan_age_s == pytest.approx(1.4)


def test_sna_and_status_names_and_unknown_frames():
    stats = BusStats(CODEC)
    stats.feed(CODEC.encode("TiltEstimate", {"TiltAngle": math.nan, "TiltRate": 0.0, "TiltStatus": 3}, 1.0, 0), 0.0)
    stats.feed(can.Message(arbitration_id=0x7A0, data=b"\x00" * 8, timestamp=1.0), 0.0)
    snap = stats.snapshot(0.1)
    assert snap.signal("TiltAngle").text == "SNA"
    assert snap.signal("TiltStatus").text == "INIT"
    assert snap.unknown_frames == 1 and snap.frames == 2


def test_truth_shown_in_view():
    stats = BusStats(CODEC)
    stats.feed(frame("TiltEstimate", 1.0, 0), 0.0)
    line = plain_line(stats.snapshot(0.1), BusLine("v:x"), Truth(angle=1.0, error=0.5))
    assert "truth=+1.000 err=+0.500" in line


def test_sparkline_levels():
    assert sparkline([0, 1, 2, 3, 4, 5, 6, 7])[0] == "\u2581\u2582\u2583\u2584\u2585\u2586\u2587\u2588"
    spark, lo, hi = sparkline([1.0, math.nan, 3.0], width=3)
    assert spark == "\u2581 \u2588" and (lo, hi) == (1.0, 3.0)
    assert sparkline([0.0, 0.0, 2.0, 2.0], width=2)[0] == "\u2581\u2588"  # mean per bucket


def test_a_message_added_to_the_dbc_appears_by_itself(tmp_path):
    """A colleague's TiltDiagC (0x222, 100 ms) with a counter: grouped, timed, rated without code changes."""
    text = (REPO / "dbc" / "tiltcan.dbc").read_text()
    extra = (
        'BO_ 546 TiltDiagC: 8 TILTCAN\n'
        ' SG_ TiltDiagCCrc : 0|8@1+ (1,0) [0|255] "" Vector__XXX\n'
        ' SG_ TiltDiagCCounter : 8|4@1+ (1,0) [0|14] "" Vector__XXX\n'
        ' SG_ DiagFramesShed : 16|16@1+ (1,0) [0|65535] "" Vector__XXX\n\n'
    )
    text = text.replace("BO_ 560 TiltParamsA", extra + "BO_ 560 TiltParamsA", 1)
    text = text.replace('BA_ "GenMsgCycleTime" BO_ 545 100;', 'BA_ "GenMsgCycleTime" BO_ 545 100;\nBA_ "GenMsgCycleTime" BO_ 546 100;')
    dbc = tmp_path / "more.dbc"
    dbc.write_text(text)
    codec = Codec(dbc)
    message = codec.message("TiltDiagC")
    assert group_of(message) == "TiltDiag"
    assert signal_kind(message, message.get_signal_by_name("DiagFramesShed")) == "counter"
    stats = BusStats(codec, window_s=1.0)
    for i in range(6):
        stats.feed(codec.encode("TiltDiagC", {"DiagFramesShed": 5 * i}, 0.1 * i, counter=i), 0.1 * i)
    snap = stats.snapshot(0.5)
    assert snap.message("TiltDiagC").expected_ms == 100.0
    assert snap.message("TiltDiagC").period_ms == pytest.approx(100.0)
    assert snap.signal("DiagFramesShed").rate_per_s == pytest.approx(50.0)
    assert any(r.name == "DiagFramesShed" for r in snap.signals["TiltDiag"])
