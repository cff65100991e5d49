"""Fault classification and the bus manager's reconnect/backoff on a fake bus."""

from __future__ import annotations

import errno

import can
import pytest

from tests.live.fakes import FakeClock, FakeLink, op_error
from tiltcan.errors import BusError
from tiltcan.live.busio import BusManager, Fault, SendResult, classify, error_classes, receive_filters
from tiltcan.live.settings import BusSettings


@pytest.mark.parametrize(
    "exc, sending, fault",
    [
        (op_error(errno.ENETDOWN), False, Fault.LINK_DOWN),
        (op_error(errno.ENODEV), False, Fault.NO_DEVICE),
        (op_error(errno.ENXIO), True, Fault.NO_DEVICE),
        (op_error(errno.ENOBUFS), True, Fault.TX_FULL),
        (can.CanOperationError("Transmit buffer full"), True, Fault.TX_FULL),
        (OSError(errno.ENETDOWN, "Network is down"), False, Fault.LINK_DOWN),
        (op_error(errno.EIO), False, Fault.OTHER),
        (can.CanOperationError("Cannot operate on a closed bus"), True, Fault.OTHER),
    ],
)
def test_classify(exc, sending, fault) -> None:
    assert classify(exc, sending) is fault


def test_filters_and_error_classes() -> None:
    assert receive_filters({0x101, 0x100}) == [
        {"can_id": 0x100, "can_mask": 0x7FF, "extended": False},
        {"can_id": 0x101, "can_mask": 0x7FF, "extended": False},
    ]
    msg = can.Message(arbitration_id=0x040 | 0x004, is_error_frame=True)
    assert error_classes(msg) == ["controller", "bus-off"]


def _manager(link: FakeLink, clock: FakeClock) -> BusManager:
    return BusManager(BusSettings(interface="fake", channel="can9"), {0x100}, clock, 0.1, 1.0, link.factory)


def test_open_failure_is_a_bus_error() -> None:
    clock = FakeClock()
    link = FakeLink(clock, state="absent")
    with pytest.raises(BusError, match="cannot open CAN bus fake:can9: No such device"):
        _manager(link, clock).open()


def test_link_down_backoff_and_reopen() -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock)
    bm = _manager(link, clock)
    bm.open()
    msg = can.Message(arbitration_id=0x200, data=bytes(8), is_extended_id=False)
    assert bm.send(msg) is SendResult.SENT
    link.set("down")
    assert bm.send(msg) is SendResult.DOWN
    assert not bm.up and bm.faults[Fault.LINK_DOWN] == 1
    # retries at 0.1, 0.3 (+0.2), 0.7 (+0.4), 1.5 (+0.8), then every 1.0 s
    attempts = []
    while clock.t < 4.0:
        before = link.opens
        bm.recv(clock.t + 0.01)
        if link.opens != before:
            attempts.append(round(clock.t, 3))
    assert attempts[:4] == [0.1, 0.3, 0.7, 1.5]
    assert all(b - a == pytest.approx(1.0) for a, b in zip(attempts[3:], attempts[4:]))
    link.set("up")
    t_up = clock.t
    while bm.send(msg) is not SendResult.SENT:
        bm.recv(clock.t + 0.01)
    assert clock.t - t_up <= 1.0 + 0.02
    assert bm.down_since is None and bm.backoff == 0.1


def test_tx_full_drops_and_does_not_go_down() -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock, tx_full=True)
    bm = _manager(link, clock)
    bm.open()
    msg = can.Message(arbitration_id=0x200, data=bytes(8), is_extended_id=False)
    assert bm.send(msg) is SendResult.DROPPED
    assert bm.up and bm.faults[Fault.TX_FULL] == 1


def test_other_errors_are_raised() -> None:
    clock = FakeClock(0.0)
    link = FakeLink(clock, send_raises=op_error(errno.EIO))
    bm = _manager(link, clock)
    bm.open()
    with pytest.raises(can.CanOperationError):
        bm.send(can.Message(arbitration_id=0x200, is_extended_id=False))
