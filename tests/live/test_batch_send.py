"""A tick's frames in one sendmmsg: the bytes on a real socket, and the per-frame results
when the kernel takes only some of them (queue full, link down)."""

from __future__ import annotations

import errno
import socket
import struct

import can
import pytest

from tests.live.fakes import FakeClock, FakeLink
from tiltcan.live import rawcan
from tiltcan.live.busio import BusManager, Fault, SendResult
from tiltcan.live.clock import SystemClock
from tiltcan.live.settings import BusSettings

pytestmark = pytest.mark.skipif(not rawcan.available(), reason="needs glibc's sendmmsg through ctypes")


def test_frames_reach_the_socket_as_linux_can_frames() -> None:
    """linux/can.h struct can_frame: u32 can_id (EFF flag for 29-bit), u8 len, 3 pad, 8 data."""
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    with a, b:
        sender = rawcan.BatchSender(a, batch=4)
        frames = [(0x200, bytes(range(8)), False), (0x18F0090A, b"\x01\x02", True), (0x7FF, b"", False)]
        assert sender.send(frames) == 3
        got = [b.recv(64) for _ in range(3)]
    assert got == [
        bytes.fromhex("00020000" "08000000" "0001020304050607"),
        bytes.fromhex("0a09f098" "02000000" "0102000000000000"),
        bytes.fromhex("ff070000" "00000000" "0000000000000000"),
    ]
    assert struct.unpack_from("=I", got[1])[0] == 0x18F0090A | 0x80000000


class _Kernel:
    """What sendmmsg does with a batch: takes ``take[k]`` frames on call k, or fails with ``fail[k]``."""

    batch = 16

    def __init__(self, script: list[int | OSError]) -> None:
        self.script = script
        self.calls: list[list[int]] = []

    def send(self, frames: list[tuple[int, bytes, bool]]) -> int:
        self.calls.append([f[0] for f in frames])
        step = self.script.pop(0)
        if isinstance(step, OSError):
            raise step
        return min(step, len(frames))


def _manager(kernel: _Kernel) -> BusManager:
    clock = FakeClock(0.0)
    bm = BusManager(BusSettings(interface="fake", channel="can9"), {0x100}, clock, 0.1, 1.0, FakeLink(clock).factory)
    bm.open()
    bm._sender = kernel  # what _attach sets on SocketCAN
    return bm


def _msgs(n: int) -> list[can.Message]:
    return [can.Message(arbitration_id=0x200 + i, data=bytes(8), is_extended_id=False) for i in range(n)]


def test_all_taken_in_one_call() -> None:
    kernel = _Kernel([5])
    assert _manager(kernel).send_all(_msgs(5)) == [SendResult.SENT] * 5
    assert kernel.calls == [[0x200, 0x201, 0x202, 0x203, 0x204]]


def test_a_full_queue_drops_the_refused_frame_and_the_rest_go_on() -> None:
    kernel = _Kernel([2, OSError(errno.ENOBUFS, "No buffer space available"), 2])
    bm = _manager(kernel)
    assert bm.send_all(_msgs(5)) == [SendResult.SENT, SendResult.SENT, SendResult.DROPPED,
                                     SendResult.SENT, SendResult.SENT]
    assert kernel.calls == [[0x200, 0x201, 0x202, 0x203, 0x204], [0x202, 0x203, 0x204], [0x203, 0x204]]
    assert bm.up and bm.faults[Fault.TX_FULL] == 1


def test_a_link_going_down_mid_batch_makes_the_rest_down() -> None:
    kernel = _Kernel([1, OSError(errno.ENETDOWN, "Network is down")])
    bm = _manager(kernel)
    assert bm.send_all(_msgs(4)) == [SendResult.SENT, SendResult.DOWN, SendResult.DOWN, SendResult.DOWN]
    assert not bm.up and bm.faults[Fault.LINK_DOWN] == 1
    assert len(kernel.calls) == 2


def test_other_errors_are_raised() -> None:
    bm = _manager(_Kernel([OSError(errno.EIO, "Input/output error")]))
    with pytest.raises(OSError):
        bm.send_all(_msgs(3))


def test_absolute_sleep_wakes_at_the_deadline_not_before() -> None:
    clock = SystemClock(absolute=True)
    if not clock.absolute:
        pytest.skip("no clock_nanosleep through ctypes")
    for delay in (0.0, 0.002, 0.02):
        deadline = clock.monotonic() + delay
        clock.sleep_until(deadline)
        assert clock.monotonic() >= deadline
    clock.sleep_until(float("-inf"))  # returns at once
