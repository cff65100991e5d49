"""The CAN bus as the live loop sees it: open, receive, send, and survive faults.

:class:`BusManager` wraps one python-can bus. Link down (ENETDOWN) and interface
removed (ENODEV, ENXIO) close the bus and retry opening it with exponential
backoff, so the daemon keeps ticking and resumes by itself when the link returns.
A full transmit queue (ENOBUFS, or python-can's "Transmit buffer full") drops the
frame: sends never block. Anything else is raised to the loop, which logs it.
"""

from __future__ import annotations

import enum
import errno
import logging
import math
import socket
from typing import Callable, Iterable

import can

from tiltcan.errors import BusError
from tiltcan.live import rawcan
from tiltcan.live.clock import Clock
from tiltcan.live.load import keep_newest
from tiltcan.live.settings import BusSettings

log = logging.getLogger(__name__)

BusFactory = Callable[[BusSettings, list[dict]], can.BusABC]

# linux/can/error.h: error classes in the error frame's CAN ID
ERROR_CLASSES = {
    0x001: "tx-timeout",
    0x002: "lost-arbitration",
    0x004: "controller",
    0x008: "protocol",
    0x010: "transceiver",
    0x020: "no-ack",
    0x040: "bus-off",
    0x080: "bus-error",
    0x100: "restarted",
    0x200: "counters",
}


def error_classes(msg: can.Message) -> list[str]:
    """Names of the error classes set in an error frame (linux/can/error.h)."""
    cid = msg.arbitration_id
    return [name for bit, name in ERROR_CLASSES.items() if cid & bit] or ["unspecified"]


class Fault(enum.Enum):
    LINK_DOWN = "link down"
    NO_DEVICE = "interface removed"
    TX_FULL = "transmit queue full"
    OTHER = "other"


_FAULTS = {
    errno.ENETDOWN: Fault.LINK_DOWN,
    errno.ENODEV: Fault.NO_DEVICE,
    errno.ENXIO: Fault.NO_DEVICE,
    errno.ENOBUFS: Fault.TX_FULL,
    errno.EAGAIN: Fault.TX_FULL,
}


def fault_errno(exc: BaseException) -> int | None:
    """The errno behind a python-can or OS error (following ``__cause__``)."""
    seen = 0
    while exc is not None and seen < 5:
        code = getattr(exc, "error_code", None)
        if code is None and isinstance(exc, OSError):
            code = exc.errno
        if isinstance(code, int):
            return code
        exc = exc.__cause__  # type: ignore[assignment]
        seen += 1
    return None


def classify(exc: BaseException, sending: bool = False) -> Fault:
    """Which bus fault ``exc`` is. On send, a python-can error without errno is
    python-can's own "Transmit buffer full" (select timed out), i.e. TX_FULL."""
    code = fault_errno(exc)
    if code is not None:
        return _FAULTS.get(code, Fault.OTHER)
    if sending and isinstance(exc, can.CanOperationError) and "buffer full" in str(exc).lower():
        return Fault.TX_FULL
    return Fault.OTHER


def receive_filters(ids: Iterable[object]) -> list[dict]:
    """Kernel receive filters passing exactly ``ids``: 11-bit IDs (data frames), or the input
    map's filters (:class:`tiltcan.vehicle.inputmap.KernelFilter`: 29-bit IDs, J1939 PGNs)."""
    out = []
    for i in ids:
        if isinstance(i, int):
            out.append({"can_id": i, "can_mask": 0x7FF, "extended": False})
        else:
            out.append(i.as_python_can())  # type: ignore[attr-defined]
    return sorted(out, key=lambda f: (f["extended"], f["can_id"]))


def default_factory(settings: BusSettings, filters: list[dict]) -> can.BusABC:
    return can.Bus(interface=settings.interface, channel=settings.channel, can_filters=filters)


class SendResult(enum.Enum):
    SENT = "sent"
    DROPPED = "dropped"  # transmit queue full
    DOWN = "down"        # no bus at the moment


class Drained:
    """One wake-up's input: the frames to handle (oldest first) and what was shed."""

    __slots__ = ("frames", "read", "shed", "shed_ids")

    def __init__(self, frames: list[can.Message], read: int = 0) -> None:
        self.frames = frames
        self.read = read      # frames taken off the socket
        self.shed = 0         # read but not handled (over budget), plus kernel drops
        self.shed_ids: set[int] = _NO_IDS  # IDs of the shed frames (a new set when there are any)


_EMPTY: list[can.Message] = []
_NO_IDS: set[int] = set()  # shared and never written: a drain without frames sheds nothing


class BusManager:
    """One python-can bus with reconnect and backoff.

    ``open()`` raises :class:`BusError` (a user error such as no such interface);
    after that, faults never raise: the bus goes down and is reopened every
    ``min_s``, doubling up to ``max_s`` between attempts.
    """

    def __init__(
        self,
        settings: BusSettings,
        input_ids: Iterable[object],
        clock: Clock,
        min_s: float = 0.1,
        max_s: float = 1.0,
        factory: BusFactory = default_factory,
        extra_filters: Iterable[dict] = (),
    ) -> None:
        self.settings = settings
        self.extra_filters = list(extra_filters)  # the output profiles' (J1939 Requests, CANopen NMT/SDO...)
        self.filters = receive_filters(input_ids) + self.extra_filters
        self.clock = clock
        self.min_s = min_s
        self.max_s = max_s
        self.factory = factory
        self.bus: can.BusABC | None = None
        self.healthy = False  # a frame went through since the last (re)open
        self.backoff = min_s
        self.retry_at = 0.0
        self.faults = {fault: 0 for fault in Fault}
        self.reopens = 0
        self.down_since: float | None = None
        self.last_fault: str = ""
        # SocketCAN: python-can's CAN_RAW socket, read in batches (rawcan), else None
        self.raw: rawcan.BatchReceiver | None = None
        self._sender: rawcan.BatchSender | None = None
        self._sock: socket.socket | None = None
        self._drops0 = 0
        self.kernel_drops = 0
        self.rcvbuf = 0  # the receive buffer the kernel granted (bytes), 0 if not SocketCAN

    @property
    def name(self) -> str:
        return f"{self.settings.interface}:{self.settings.channel}"

    @property
    def up(self) -> bool:
        return self.bus is not None

    def open(self) -> None:
        """The first open: a failure here is the user's (no such interface, ...)."""
        try:
            self.bus = self.factory(self.settings, self.filters)
        except (OSError, can.CanError, ValueError, ImportError) as exc:
            raise BusError(f"cannot open CAN bus {self.name}: {_reason(exc)}") from exc
        self._attach(self.bus)
        log.info("CAN bus %s open, receiving IDs %s%s", self.name,
                 " ".join(f"0x{f['can_id']:03X}" + ("/x" if f.get("extended") else "") for f in self.filters) or "none",
                 f"; batch receive, SO_RCVBUF {self.rcvbuf} bytes" if self.raw else "")

    def _attach(self, bus: can.BusABC) -> None:
        """Batch receive and plain sends on a SocketCAN bus's own socket (see rawcan)."""
        self.raw, self._sender, self._sock = None, None, None
        sock = getattr(bus, "socket", None)
        if self.settings.interface != "socketcan" or not isinstance(sock, socket.socket) or not rawcan.available():
            return
        want = self.settings.rcvbuf_bytes
        if want > 0:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, want)
        self.rcvbuf = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        self.raw, self._sock = rawcan.BatchReceiver(sock, rawcan.BATCH), sock
        self._sender = rawcan.BatchSender(sock, rawcan.SEND_BATCH)
        self._drops0 = 0

    def drain(self, budget: int, per_id: int, max_read: int) -> Drained:
        """Every frame pending (up to ``max_read``), without blocking: the newest
        ``per_id`` of each ID, at most ``budget``, to handle; the rest shed (oldest first).

        SocketCAN: one ``recvmmsg`` per ``rawcan.BATCH`` frames, kernel timestamps from
        the ancillary data, frames built only for what is kept. Other interfaces:
        python-can's ``recv(0)`` until it returns None. A down bus is reopened when due.
        """
        bus = self.bus
        if bus is None:
            self.recv(-math.inf)
            return Drained(_EMPTY)
        if self.raw is None:
            return self._drain_generic(bus, budget, per_id, max_read)
        try:
            return self._drain_raw(self.raw, budget, per_id, max_read)
        except OSError as exc:
            self._fault(exc, sending=False)
            return Drained(_EMPTY)

    def _drain_generic(self, bus: can.BusABC, budget: int, per_id: int, max_read: int) -> Drained:
        got: list[can.Message] = []
        for _ in range(max_read):
            msg = self._receive(bus, 0.0)
            if msg is None:
                break
            got.append(msg)
        out = Drained(got, len(got))
        if len(got) > per_id:
            keep = keep_newest([m.arbitration_id for m in got], budget, per_id)
            if keep is not None:
                out.frames = [got[i] for i in keep]
                kept = set(keep)
                out.shed_ids = {m.arbitration_id for i, m in enumerate(got) if i not in kept}
                out.shed = len(got) - len(keep)
        return out

    def _drain_raw(self, raw: rawcan.BatchReceiver, budget: int, per_id: int, max_read: int) -> Drained:
        out = Drained([], 0)
        out.shed_ids = set()
        kept: list[rawcan.RawFrame] = []
        while out.read < max_read:
            n = raw.receive()
            if n == 0:
                break
            out.read += n
            keep = keep_newest(raw.ids(n), budget, per_id) if n > per_id else None
            if keep is None:
                kept += [raw.frame(i) for i in range(n)]
            else:
                ids = raw.ids(n)
                kept_set = set(keep)
                out.shed += n - len(keep)
                out.shed_ids.update(ids[i] & rawcan.CAN_EFF_MASK for i in range(n) if i not in kept_set)
                kept += [raw.frame(i) for i in keep]
            if n < raw.batch:
                break
        if len(kept) > per_id and out.read > raw.batch:  # several batches: the newest of them all
            keep = keep_newest([f[1] for f in kept], budget, per_id)
            if keep is not None:
                kept_set = set(keep)
                out.shed += len(kept) - len(keep)
                out.shed_ids.update(f[1] & rawcan.CAN_EFF_MASK for i, f in enumerate(kept) if i not in kept_set)
                kept = [kept[i] for i in keep]
        drops = raw.drops - self._drops0
        if drops > 0:
            self._drops0 = raw.drops
            self.kernel_drops += drops
            out.shed += drops
        if out.read and not self.healthy:
            self._mark_healthy()
        out.frames = [rawcan.message(*f) for f in kept]
        return out

    def set_input_ids(self, ids: Iterable[object]) -> None:
        self.filters = receive_filters(ids) + self.extra_filters
        if self.bus is not None:
            self.bus.set_filters(self.filters)

    def recv(self, deadline: float) -> can.Message | None:
        """A frame received before ``deadline`` (monotonic), or None.

        While the bus is down this sleeps until the deadline or the next reopen
        attempt, whichever is first, and tries to reopen.
        """
        if self.bus is None:
            now = self.clock.monotonic()
            if now >= self.retry_at:
                self._reopen(now)
            if self.bus is None:
                self.clock.sleep_until(min(deadline, self.retry_at))
                return None
        return self._receive(self.bus, max(0.0, deadline - self.clock.monotonic()))

    def poll(self) -> can.Message | None:
        """A frame already received, or None at once (reopens a down bus when due)."""
        bus = self.bus
        if bus is None:
            return self.recv(-math.inf)
        return self._receive(bus, 0.0)

    def _receive(self, bus: can.BusABC, timeout: float) -> can.Message | None:
        """One ``bus.recv``; a fault is handled (and None returned), a frame heals."""
        try:
            msg = bus.recv(timeout)
        except (can.CanError, OSError) as exc:
            self._fault(exc, sending=False)
            return None
        if msg is not None and not self.healthy:
            self._mark_healthy()
        return msg

    def send(self, msg: can.Message) -> SendResult:
        """Send without blocking; faults become results, others are raised."""
        if self.bus is None:
            return SendResult.DOWN
        try:
            if self._sock is not None:
                rawcan.send_frame(self._sock, msg.arbitration_id, bytes(msg.data), msg.is_extended_id)
            else:
                self.bus.send(msg, timeout=0.0)
        except (can.CanError, OSError) as exc:
            return self._fault(exc, sending=True)
        if not self.healthy:
            self._mark_healthy()
        return SendResult.SENT

    def send_all(self, msgs: list[can.Message]) -> list[SendResult]:
        """:meth:`send` of each frame, in order: on SocketCAN one ``sendmmsg`` for up to
        ``rawcan.SEND_BATCH`` frames. A frame the kernel refuses is the first of the rest
        (sendmmsg stops there): it is DROPPED (queue full) and the rest go on, or the bus
        goes DOWN with it and the rest are DOWN too, frame by frame as with :meth:`send`."""
        if self._sender is None or len(msgs) < 2:
            return [self.send(m) for m in msgs]
        frames = [(m.arbitration_id, bytes(m.data), m.is_extended_id) for m in msgs]
        results: list[SendResult] = []
        i = 0
        while i < len(frames):
            sender = self._sender
            if sender is None:  # went down on an earlier frame of this batch
                results.extend([SendResult.DOWN] * (len(frames) - i))
                break
            try:
                sent = sender.send(frames[i:i + sender.batch])
            except OSError as exc:
                results.append(self._fault(exc, sending=True))
                i += 1
                continue
            results.extend([SendResult.SENT] * sent)
            i += sent
            if not self.healthy:
                self._mark_healthy()
        return results

    def _mark_healthy(self) -> None:
        self.healthy = True
        self.backoff = self.min_s
        if self.down_since is not None:
            log.info("CAN bus %s is back after %.1f s", self.name, self.clock.monotonic() - self.down_since)
            self.down_since = None

    def _fault(self, exc: BaseException, sending: bool) -> SendResult:
        fault = classify(exc, sending)
        self.faults[fault] += 1
        if fault is Fault.TX_FULL:
            return SendResult.DROPPED
        if fault is Fault.OTHER:
            raise exc
        self._go_down(f"{fault.value} ({_reason(exc)})")
        return SendResult.DOWN

    def _go_down(self, why: str) -> None:
        now = self.clock.monotonic()
        if self.down_since is None:
            self.down_since = now
            log.warning("CAN bus %s: %s; retrying in the background", self.name, why)
        else:
            log.debug("CAN bus %s still failing: %s", self.name, why)
        self.last_fault = why
        self._shutdown()
        if self.healthy:
            self.backoff = self.min_s
        self.retry_at = now + self.backoff
        self.backoff = min(self.max_s, self.backoff * 2)
        self.healthy = False

    def _reopen(self, now: float) -> None:
        # python-can logs every failed open at ERROR; one warning per outage is ours
        can_log = logging.getLogger("can")
        level = can_log.level
        can_log.setLevel(logging.CRITICAL)
        try:
            self.bus = self.factory(self.settings, self.filters)
        except (OSError, can.CanError, ValueError) as exc:
            self.last_fault = _reason(exc)
            log.debug("CAN bus %s: reopen failed: %s", self.name, self.last_fault)
            self.retry_at = now + self.backoff
            self.backoff = min(self.max_s, self.backoff * 2)
            return
        finally:
            can_log.setLevel(level)
        self.reopens += 1
        try:
            self._attach(self.bus)
        except OSError as exc:
            self._fault(exc, sending=False)
            return
        log.debug("CAN bus %s reopened", self.name)

    def _shutdown(self) -> None:
        self.raw, self._sender, self._sock = None, None, None
        bus, self.bus = self.bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except (can.CanError, OSError) as exc:
                log.debug("CAN bus %s: error while closing: %s", self.name, exc)

    def close(self) -> None:
        self._shutdown()


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__
