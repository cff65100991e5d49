"""The pipeline: schedule, status and deadlines, E2E and fault counting."""

from __future__ import annotations

import math

import can
import pytest
from hypothesis import HealthCheck, given, settings as hsettings, strategies as st

from tiltcan.config import load_settings
from tiltcan.logs import run_frames
from tiltcan.pipeline import Pipeline
from tests.wire.test_e2e import reference_crc

RATES = {"pendulum": 500.0, "gyro": 500.0, "accel": 200.0}
STATUS = {0: "OK", 1: "DEGRADED", 2: "INVALID", 3: "INIT"}


def _run(frames, settings=None):
    p = Pipeline(settings or load_settings())
    return p, list(run_frames(p, frames))


def _decoded(p, out, name):
    m = p.codec.message(name)
    return [(f.timestamp, m.decode(bytes(f.data), decode_choices=False)) for f in out if f.arbitration_id == m.frame_id]


def test_every_output_at_its_cycle_time_and_e2e_valid(sensors):
    p, out = _run(sensors.stream(100.0, 103.0, RATES))
    for message in p.codec.db.messages:
        if message.senders != ["TILTCAN"]:
            continue
        times = [f.timestamp for f in out if f.arbitration_id == message.frame_id]
        periods = [b - a for a, b in zip(times, times[1:])]
        assert len(times) >= 3 * 1000 / message.cycle_time - 1, message.name
        assert max(abs(d - message.cycle_time / 1000) for d in periods) < 1e-9, message.name
    for f in out:
        assert f.data[0] == reference_crc(f.arbitration_id, bytes(f.data[1:])), hex(f.arbitration_id)
    counters = [f.data[1] & 0xF for f in out if f.arbitration_id == 0x200]
    assert all((b - a) % 15 == 1 for a, b in zip(counters, counters[1:]))


def test_frames_due_together_leave_in_can_priority_order(sensors):
    """TiltEstimate (the lowest ID) first in every tick, never behind diagnostics."""
    p = Pipeline(load_settings())
    p.start(0.0)
    ticks = [p.tick(0.01 * k + 1e-9) for k in range(101)]  # a live tick starts at or after its deadline
    full = ticks[0]
    assert len(full) == 11  # every output message of the DBC, TiltDiagC and TiltDiagD included
    assert [f.arbitration_id for f in full] == sorted(f.arbitration_id for f in full)
    assert all(t[0].arbitration_id == 0x200 for t in ticks)


def test_status_init_until_inputs_then_ok(sensors):
    p = Pipeline(load_settings())
    p.start(0.0)
    first = p.tick(0.0)
    est = [f for f in first if f.arbitration_id == 0x200][0]
    assert p.codec.message("TiltEstimate").decode(bytes(est.data))["TiltStatus"] == "INIT"
    assert bytes(est.data[2:5]) == bytes.fromhex("000080")  # TiltAngle SNA while INIT
    out = list(run_frames(p, sensors.stream(0.0, 2.0, RATES)))
    last = _decoded(p, out, "TiltEstimate")[-1][1]
    assert STATUS[last["TiltStatus"]] == "OK"
    assert last["TiltAngle"] == pytest.approx(5.0, abs=0.05)


def test_outputs_flow_with_no_sensors_and_flag_timeouts():
    p = Pipeline(load_settings())
    p.start(0.0)
    out = []
    t = 0.0
    while t < 1.0:
        out += p.tick(t)
        t = p.next_due()
    est = _decoded(p, out, "TiltEstimate")
    assert len(est) == 100 and all(STATUS[v["TiltStatus"]] == "INIT" for _, v in est)
    diag = _decoded(p, out, "TiltDiagA")[-1][1]
    assert diag["DiagPendulumTimeout"] == diag["DiagGyroTimeout"] == diag["DiagAccelTimeout"] == 1


def test_needed_input_lost_is_invalid_and_recovers(sensors):
    frames = sensors.stream(0.0, 2.0, RATES)
    frames += [f for f in sensors.stream(2.0, 3.0, RATES) if f.arbitration_id != 0x100]  # pendulum stops
    frames += sensors.stream(3.0, 5.0, RATES)  # and returns
    frames.sort(key=lambda m: m.timestamp)
    p, out = _run(frames)
    est = _decoded(p, out, "TiltEstimate")
    diag = _decoded(p, out, "TiltDiagA")
    at = lambda series, t: next(v for ts, v in series if ts >= t)  # noqa: E731
    assert STATUS[at(est, 1.9)["TiltStatus"]] == "OK"
    assert STATUS[at(est, 2.9)["TiltStatus"]] == "INVALID"
    assert at(est, 2.9)["TiltAngle"] < -8000  # SNA, not a stale angle
    assert at(diag, 2.9)["DiagPendulumTimeout"] == 1 and at(diag, 2.9)["DiagGyroTimeout"] == 0
    assert STATUS[at(est, 4.9)["TiltStatus"]] == "OK"
    assert at(diag, 4.9)["DiagPendulumTimeout"] == 0


def test_optional_input_lost_is_degraded(sensors):
    frames = sensors.stream(0.0, 2.0, RATES)
    frames += [f for f in sensors.stream(2.0, 3.0, RATES) if f.arbitration_id != 0x102]  # accel stops
    frames.sort(key=lambda m: m.timestamp)
    p, out = _run(frames)
    est = _decoded(p, out, "TiltEstimate")
    last = est[-1][1]
    assert STATUS[last["TiltStatus"]] == "DEGRADED"
    assert last["TiltAngle"] == pytest.approx(5.0, abs=0.1)
    algos = _decoded(p, out, "TiltAlgorithmsA")[-1][1]
    assert algos["TiltAccel"] < -8000 and algos["TiltPendulum"] == pytest.approx(5.0, abs=0.01)


def test_deadline_is_three_observed_periods(sensors):
    p = Pipeline(load_settings())
    list(run_frames(p, sensors.stream(0.0, 1.0, {"gyro": 100.0})))
    assert p.inputs["gyro"].deadline() == pytest.approx(0.03, rel=1e-6)
    configured = load_settings(overrides={"inputs.gyro.deadline_s": 0.5})
    p = Pipeline(configured)
    list(run_frames(p, sensors.stream(0.0, 1.0, {"gyro": 100.0})))
    assert p.inputs["gyro"].deadline() == 0.5


def test_e2e_faults_are_counted_and_rejected(sensors):
    good = sensors.stream(0.0, 1.0, {"gyro": 100.0})
    bad_crc = can.Message(timestamp=0.5005, arbitration_id=0x101, is_extended_id=False,
                          data=bytes([good[50].data[0] ^ 0xFF]) + bytes(good[50].data[1:]))
    repeated = can.Message(timestamp=0.5006, arbitration_id=0x101, is_extended_id=False, data=bytes(good[50].data))
    frames = good[:51] + [bad_crc, repeated] + good[51:60] + good[63:]  # 3 frames lost
    p, _ = _run(frames)
    c = p.counters
    assert (c.e2e_errors, c.frames_lost, c.invalid_frames) == (2, 3, 0)
    assert c.inputs_used == len(good) - 3


def test_e2e_check_can_be_switched_off_per_input(sensors):
    frames = sensors.stream(0.0, 1.0, {"gyro": 100.0, "pendulum": 100.0})
    for f in frames:
        f.data[0] ^= 0x5A  # no sensor sends a valid CRC
    p, _ = _run(frames, load_settings(overrides={"inputs.gyro.e2e": False}))
    assert p.counters.inputs_used == 100 and p.counters.e2e_errors == 100


def test_late_tick_is_not_bunched(sensors):
    p = Pipeline(load_settings())
    p.start(0.0)
    p.tick(0.0)
    out = p.tick(0.0555)  # 5.55 TiltEstimate periods late
    ids = [f.arbitration_id for f in out]
    assert ids.count(0x200) == 1
    assert p.next_due() > 0.0555
    assert p.schedule.skipped >= 4


@hsettings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(
    st.sampled_from([0x100, 0x101, 0x102, 0x103, 0x200, 0x7FF, 0x1FFFFFFF]) | st.integers(0, 0x7FF),
    st.binary(min_size=0, max_size=8),
    st.booleans(),
    st.floats(min_value=-1e3, max_value=1e3) | st.sampled_from([math.nan, math.inf]),
), max_size=60))
def test_random_frames_never_raise_and_are_all_counted(frames):
    p = Pipeline(load_settings())
    for fid, data, error, t in frames:
        msg = can.Message(timestamp=t, arbitration_id=fid, is_extended_id=fid > 0x7FF, data=data,
                          is_error_frame=error and fid == 0x7FF)
        p.feed(msg)
        if math.isfinite(t) and p.next_due() <= t:
            p.tick(t)
    c = p.counters
    assert c.frames_in == len(frames)
    assert c.frames_in == c.inputs_used + c.e2e_errors + c.invalid_frames + c.ignored_frames + c.bus_errors


def test_garbage_on_input_ids_counts_as_e2e_errors():
    """Like `cangen -L 8` on every input ID: a random payload fails the CRC (255 in
    256), so it is an E2E error before anyone looks at its values."""
    import random

    rng = random.Random(7)
    p = Pipeline(load_settings())
    n = 400
    for i in range(n):
        data = bytes(rng.randrange(256) for _ in range(8))
        p.feed(can.Message(timestamp=i * 0.001, arbitration_id=0x100 + i % 4, is_extended_id=False, data=data))
    c = p.counters
    assert c.e2e_errors >= 0.97 * n
    assert c.e2e_errors + c.invalid_frames + c.inputs_used == n


def test_a_frame_with_a_timestamp_going_back_is_invalid_not_lost(sensors):
    frames = sensors.stream(0.0, 1.0, {"gyro": 100.0})
    frames[50].timestamp = frames[48].timestamp - 0.001  # stamped out of order, counter in order
    p, _ = _run(frames)
    c = p.counters
    assert (c.invalid_frames, c.frames_lost, c.e2e_errors) == (1, 0, 0)


def test_shedding_is_degraded_counted_in_tilt_diag_c_and_not_counted_as_lost(sensors):
    """The live loop sheds: TiltStatus DEGRADED (never OK) while it does, OK again after;
    the shed frames are in DiagFramesShed, and the gap they leave in an input's alive
    counter is not counted again in DiagFramesLost."""
    p = Pipeline(load_settings())
    frames = sensors.stream(0.0, 3.0, RATES)
    first = {}
    for i, f in enumerate(frames):
        if f.timestamp >= 1.0:
            first.setdefault(f.arbitration_id, i)
    shed = set(first.values())  # one frame of each sensor the loop had no budget for
    resume = max(shed) + 1
    out: list[can.Message] = []
    status = {}
    for i, f in enumerate(frames):
        if i in shed:
            continue
        if i == resume:
            p.note_shed(len(shed), set(first))
        p.shedding = 1.0 <= f.timestamp < 2.0
        out += p.tick(f.timestamp) if f.timestamp >= p.next_due() else []
        p.feed(f)
    est = _decoded(p, out, "TiltEstimate")
    for t, v in est:
        status.setdefault(int(t), set()).add(STATUS[v["TiltStatus"]])
    assert status[1] == {"DEGRADED"} and "OK" in status[0] and status[2] == {"OK"}
    diag = [v for _, v in _decoded(p, out, "TiltDiagC")]
    assert diag[-1]["DiagFramesShed"] == 3 and p.counters.frames_lost == 0
    assert {v["DiagShedding"] for v in diag} == {0, 1}
    assert diag[-1]["DiagFramesInRate"] == 65535  # SNA: not live, no load figures


def test_a_burst_of_frames_does_not_collapse_the_period_or_invent_lost_frames(sensors):
    """After a stall a sender (or the receiving loop) catches up: 50 gyro frames 10 us apart.
    The period (and with it the deadline) stays near 2 ms, the sensor is not reported
    missing afterwards, and no frame is counted lost but for the 100 ms the counter gap
    itself cannot tell from 3 laps of 15 (before: 15 more per frame after the burst)."""
    p = Pipeline(load_settings())
    frames = sensors.stream(0.0, 1.0, {"gyro": 500.0})
    burst = sensors.stream(1.0, 1.1, {"gyro": 500.0})
    for i, f in enumerate(burst):
        f.timestamp = 1.1 + 1e-5 * i  # the 100 ms of frames arrive at once, at the end
    after = sensors.stream(1.1, 2.0, {"gyro": 500.0})
    for f in after:
        f.timestamp += 0.001  # just after the burst, then every 2 ms again
    list(run_frames(p, frames + burst + after))
    gyro = p.inputs["gyro"]
    assert 0.0015 < gyro.period < 0.0025, gyro.period
    assert p.counters.frames_lost <= 45
    assert not gyro.missing(after[-1].timestamp + 0.001, 0.0)
