"""The monitor's loop on a fake bus and clock: plain lines, link down/up, --record, never sends."""

from __future__ import annotations

import io

from tests.live.fakes import FakeClock, FakeLink
from tiltcan.live.busio import receive_filters
from tiltcan.live.settings import BusSettings
from tiltcan.logs import read_frames
from tiltcan.monitor.loop import Monitor
from tiltcan.wire import Codec

CODEC = Codec()


def _link(clock: FakeClock, seconds: float) -> FakeLink:
    link = FakeLink(clock)
    for i in range(int(seconds / 0.01)):
        t = clock.t + 0.01 * (i + 1)
        link.schedule(t, CODEC.encode("TiltEstimate", {"TiltAngle": 2.0, "TiltRate": 0.0, "TiltStatus": 0}, 0.0,
                                      counter=i % 15))
    return link


def _up(link: FakeLink, clock: FakeClock) -> None:
    """The link returns; what was sent while it was down never reached anyone."""
    link.frames[:] = [(t, m) for t, m in link.frames if t >= clock.t]
    link.set("up")


def _monitor(link: FakeLink, clock: FakeClock, **kw) -> tuple[Monitor, io.StringIO]:
    out = io.StringIO()
    every_id = receive_filters(range(0x800))
    monitor = Monitor(BusSettings("fake", "can9"), live=False, out=out, clock=clock,
                      bus_factory=lambda s, f: link.factory(s, every_id), **kw)
    return monitor, out


def test_one_plain_line_per_second_and_survives_link_down_up(tmp_path):
    clock = FakeClock()
    link = _link(clock, 6.0)
    t0 = clock.t
    clock.at(t0 + 2.05, lambda: link.set("down"))
    clock.at(t0 + 3.55, lambda: _up(link, clock))
    monitor, out = _monitor(link, clock, duration_s=6.0, record=tmp_path / "seen.log")
    assert monitor.run() == 0
    lines = out.getvalue().splitlines()
    assert 6 <= len(lines) <= 7  # t = 0, 1, ..., 5 and the final state at 6
    assert all("\x1b[" not in line for line in lines)
    down = [line for line in lines if "bus=DOWN" in line]
    assert down and "link down" in down[0]
    assert "tiltcan=running" in lines[-1] and "TiltEstimate=10.00ms(+0.0%)" in lines[-1]
    assert link.opens >= 2  # reopened after the link came back
    assert link.sent == []  # read-only
    # the recording holds what was received: 6 s of 10 ms frames minus the 1.5 s outage
    recorded = list(read_frames(tmp_path / "seen.log"))
    assert 440 <= len(recorded) <= 452
    assert (tmp_path / "seen.log").read_text().startswith("(")  # candump -L: (stamp) can9 200#...
    assert " can9 200#" in (tmp_path / "seen.log").read_text().splitlines()[0]


def test_lost_frames_during_the_outage_are_counted_from_the_counter_and_time():
    clock = FakeClock()
    link = _link(clock, 4.0)
    clock.at(clock.t + 1.005, lambda: link.set("down"))
    clock.at(clock.t + 1.505, lambda: _up(link, clock))
    monitor, _ = _monitor(link, clock, duration_s=4.0)
    monitor.run()
    row = monitor.stats.snapshot(clock.t).message("TiltEstimate")
    assert row.frames + row.lost == 400  # every frame sent is either seen or counted lost
    assert 50 <= row.lost <= 150  # the 0.5 s outage, plus up to one reopen backoff (max 1 s)


def test_a_record_that_cannot_be_opened_closes_the_bus(tmp_path):
    import pytest

    from tiltcan.errors import TiltcanError

    clock = FakeClock()
    link = _link(clock, 1.0)
    buses = []

    def factory(settings, filters):
        buses.append(link.factory(settings, receive_filters(range(0x800))))
        return buses[-1]

    monitor = Monitor(BusSettings("fake", "can9"), live=False, out=io.StringIO(), clock=clock, duration_s=1.0,
                      record=tmp_path / "no" / "seen.log", bus_factory=factory)
    with pytest.raises(TiltcanError, match="does not exist"):
        monitor.run()
    assert buses and all(b.closed for b in buses)
