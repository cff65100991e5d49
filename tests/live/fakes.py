"""Fakes for the live loop's tests: a clock that only moves when told, a scripted
bus whose link can go down or disappear, and a minimal pipeline."""

from __future__ import annotations

import errno
import math
from dataclasses import dataclass, field
from typing import Callable

import can

WALL_OFFSET = 1.7e9  # the fake wall clock runs this far ahead of the monotonic one


class FakeClock:
    def __init__(self, t0: float = 100.0) -> None:
        self.t = t0
        self.wall_offset = WALL_OFFSET
        self.hooks: list[tuple[float, Callable[[], None]]] = []  # (time, action), run once
        self.steps: list[tuple[float, float]] = []  # (monotonic time, wall offset from then on)

    def monotonic(self) -> float:
        return self.t

    def wall(self) -> float:
        return self.t + self.wall_offset

    def sleep_until(self, deadline: float) -> None:
        self.advance_to(deadline)

    def step_wall(self, delta: float) -> None:
        """The wall clock jumps by ``delta`` now (NTP step, operator)."""
        self.wall_offset += delta
        self.steps.append((self.t, self.wall_offset))

    def wall_at(self, t: float) -> float:
        """The wall-clock reading at monotonic ``t`` (what a kernel stamp then says)."""
        offset = WALL_OFFSET if not self.steps or t < self.steps[0][0] else self.wall_offset
        for since, value in self.steps:
            if since <= t:
                offset = value
        return t + offset

    def advance_to(self, t: float) -> None:
        if t > self.t:
            self.t = t
        self._fire()

    def at(self, t: float, action: Callable[[], None]) -> None:
        self.hooks.append((t, action))
        self.hooks.sort(key=lambda h: h[0])

    def _fire(self) -> None:
        while self.hooks and self.hooks[0][0] <= self.t:
            _, action = self.hooks.pop(0)
            action()


def op_error(code: int) -> can.CanOperationError:
    cause = OSError(code, errno.errorcode.get(code, "?"))
    err = can.CanOperationError(f"fake: {cause.strerror}", code)
    err.__cause__ = cause
    return err


@dataclass
class FakeLink:
    """The interface the fake buses sit on: 'up', 'down' or 'absent'."""

    clock: FakeClock
    state: str = "up"
    generation: int = 0        # bumped when the interface is re-created
    frames: list[tuple[float, can.Message]] = field(default_factory=list)  # (monotonic time, frame)
    sent: list[tuple[float, can.Message]] = field(default_factory=list)
    tx_full: bool = False      # every send fails with ENOBUFS
    opens: int = 0
    send_raises: BaseException | None = None

    def set(self, state: str) -> None:
        if state == "absent" and self.state != "absent":
            self.generation += 1
        self.state = state

    def factory(self, settings, filters) -> "FakeBus":
        if self.state == "absent":
            raise OSError(errno.ENODEV, "No such device")
        self.opens += 1
        return FakeBus(self, filters)

    def schedule(self, t: float, msg: can.Message) -> None:
        self.frames.append((t, msg))
        self.frames.sort(key=lambda f: f[0])


class FakeBus:
    """Behaves like python-can's socketcan bus on the fake link (kernel semantics)."""

    def __init__(self, link: FakeLink, filters: list[dict]) -> None:
        self.link = link
        self.generation = link.generation
        self.ids = {f["can_id"] for f in filters}
        # binding to a down interface succeeds, with ENETDOWN pending
        self.pending: int | None = errno.ENETDOWN if link.state == "down" else None
        self.was_down = link.state == "down"
        self.closed = False

    def _check(self) -> None:
        link = self.link
        if self.closed:
            raise can.CanOperationError("Cannot operate on a closed bus")
        if link.state == "absent" or link.generation != self.generation:
            if self.generation is not None:
                self.generation = None  # reported once, then the socket is unbound
                raise op_error(errno.ENODEV)
            raise op_error(errno.ENXIO)
        if link.state == "down" and not self.was_down:
            self.was_down = True
            raise op_error(errno.ENETDOWN)
        if link.state == "up":
            self.was_down = False
        if self.pending is not None:
            code, self.pending = self.pending, None
            raise op_error(code)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        clock = self.link.clock
        end = clock.t + (timeout or 0.0)
        self._check()
        frames = self.link.frames
        while frames and frames[0][0] <= end:
            t, msg = frames.pop(0)
            clock.advance_to(t)
            self._check()
            if self.link.state != "up":
                continue  # lost while the link is down
            if msg.is_error_frame or msg.arbitration_id in self.ids:
                msg.timestamp = clock.wall_at(t)  # stamped on arrival, as the kernel does
                return msg
        clock.advance_to(end)
        self._check()
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check()
        if self.link.state == "down":
            raise op_error(errno.ENETDOWN)
        if self.link.send_raises is not None:
            raise self.link.send_raises
        if self.link.tx_full:
            raise op_error(errno.ENOBUFS)
        self.link.sent.append((self.link.clock.t, msg))

    def set_filters(self, filters) -> None:
        self.ids = {f["can_id"] for f in filters}

    def shutdown(self) -> None:
        self.closed = True


@dataclass
class FakeCounters:
    overruns: int = 0
    bus_errors: int = 0
    tx_dropped: int = 0


class FakePipeline:
    """The Pipeline contract with two outputs (0x200 every 10 ms, 0x220 every 100 ms)."""

    PERIODS = {0x200: 0.010, 0x220: 0.100}

    def __init__(self, settings=None) -> None:
        self.input_ids = frozenset({0x100, 0x101})
        self.kernel_filters = sorted(self.input_ids)  # 11-bit IDs, as the real pipeline's own inputs
        self.extended_inputs = False
        self.counters = FakeCounters()
        self.status = "INIT"
        self.fed: list[can.Message] = []
        self.due: dict[int, float] = {}
        self.reloaded: list = []
        self.tick_raises: BaseException | None = None
        self.feed_raises: BaseException | None = None
        self.shed = 0
        self.shed_ids: set[int] = set()
        self.shedding = False
        self.shedding_seen: list[tuple[float, bool]] = []  # (time fed, shedding then)

    def note_shed(self, frames: int, can_ids=()) -> None:
        self.shed += frames
        self.shed_ids |= set(can_ids)

    def feed(self, msg: can.Message) -> None:
        if self.feed_raises is not None:
            raise self.feed_raises
        self.fed.append(msg)
        self.shedding_seen.append((msg.timestamp, self.shedding))
        self._start(msg.timestamp)

    def _start(self, t: float) -> None:
        if not self.due:
            self.due = {cid: t for cid in self.PERIODS}

    def next_due(self) -> float:
        return min(self.due.values()) if self.due else math.inf

    def tick_iter(self, now: float) -> list[can.Message]:
        return self.tick(now)

    def tick(self, now: float) -> list[can.Message]:
        if self.tick_raises is not None:
            raise self.tick_raises
        self._start(now)
        out = []
        for cid, due in self.due.items():
            if due <= now:
                out.append(can.Message(arbitration_id=cid, data=bytes(8), is_extended_id=False, timestamp=due))
                period = self.PERIODS[cid]
                k = math.floor((now - due) / period) + 1
                self.due[cid] = due + k * period
        return out

    def note_overrun(self) -> None:
        self.counters.overruns += 1

    def note_bus_error(self, msg=None) -> None:
        self.counters.bus_errors += 1

    def note_tx_dropped(self) -> None:
        self.counters.tx_dropped += 1

    def reload(self, settings) -> None:
        self.reloaded.append(settings)
