"""SocketCAN without a system call per frame: batch receive, batch send.

python-can's ``SocketcanBus.recv`` costs five system calls per frame in the UML
guest (``pselect6``, ``recvmsg`` and the ``clock_gettime`` reads of its timeout
bookkeeping; docs/benchmarks.md has the counts), and its ``send`` a ``pselect6`` and
two clock reads besides the ``sendto``. This module works on the CAN_RAW socket that
python-can opened (``bus.socket``), so opening, filters and the rest stay python-can's:

* :class:`BatchReceiver` reads every pending frame with ``recvmmsg(2)`` (up to
  ``batch`` per call, non-blocking): one call per wake-up while fewer frames than that
  are queued, since a short batch means the queue is empty. Each frame keeps the
  kernel's receive timestamp (``SO_TIMESTAMPNS`` ancillary data, which python-can
  turns on) and the socket's drop counter (``SO_RXQ_OVFL``: frames the kernel threw
  away because the receive buffer was full).
* :class:`BatchSender` sends a tick's frames with one ``sendmmsg(2)``
  (``MSG_DONTWAIT``); :func:`send_frame` is one ``send(MSG_DONTWAIT)``.
glibc is reached through :mod:`ctypes`; where it is missing :func:`available` says so
and the caller keeps python-can's own calls.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import socket
import struct
from typing import Callable

import can

SO_TIMESTAMPNS = 35  # asm-generic/socket.h
SO_RXQ_OVFL = 40
MSG_DONTWAIT = socket.MSG_DONTWAIT
CANFD_MTU = 72
CAN_MTU = 16
CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF
CONTROL_BYTES = 64  # CMSG_SPACE(timespec) + CMSG_SPACE(u32) = 32 + 24, rounded up

_FRAME_HEAD = struct.Struct("=IB")  # can_id, len (linux/can.h struct can_frame / canfd_frame)
_CAN_FRAME = struct.Struct("=IB3x8s")
_CMSG_HEAD = struct.Struct("=Qii")  # cmsg_len (size_t), cmsg_level, cmsg_type
_TIMESPEC = struct.Struct("=qq")
_U32 = struct.Struct("=I")
_ID_STRIDE = CANFD_MTU // 4  # can_id of slot i at u32 index i * 18


class _IoVec(ctypes.Structure):
    _fields_ = [("iov_base", ctypes.c_void_p), ("iov_len", ctypes.c_size_t)]


class _MsgHdr(ctypes.Structure):
    _fields_ = [
        ("msg_name", ctypes.c_void_p),
        ("msg_namelen", ctypes.c_uint32),
        ("msg_iov", ctypes.POINTER(_IoVec)),
        ("msg_iovlen", ctypes.c_size_t),
        ("msg_control", ctypes.c_void_p),
        ("msg_controllen", ctypes.c_size_t),
        ("msg_flags", ctypes.c_int),
    ]


class _MMsgHdr(ctypes.Structure):
    _fields_ = [("msg_hdr", _MsgHdr), ("msg_len", ctypes.c_uint)]


def _libc() -> ctypes.CDLL | None:
    try:
        lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        lib.recvmmsg  # noqa: B018 - probe the symbols once
        lib.sendmmsg  # noqa: B018
    except (OSError, AttributeError):
        return None
    return lib


_LIBC = _libc()


def available() -> bool:
    """True where glibc's recvmmsg can be called."""
    return _LIBC is not None


def _mmsg_array(frames: ctypes.Array, iov: ctypes.Array, batch: int, stride: int) -> ctypes.Array:
    """``batch`` mmsghdr slots, slot i pointing at ``frames[i * stride : (i + 1) * stride]``."""
    msgs = (_MMsgHdr * batch)()
    base = ctypes.addressof(frames)
    for i in range(batch):
        iov[i].iov_base = base + i * stride
        iov[i].iov_len = stride
        hdr = msgs[i].msg_hdr
        hdr.msg_iov = ctypes.pointer(iov[i])
        hdr.msg_iovlen = 1
    return msgs


# A received frame: (kernel timestamp in the wall-clock base, can_id with flags, data).
RawFrame = tuple[float, int, bytes]


class BatchReceiver:
    """``recvmmsg`` on one CAN_RAW socket into buffers allocated once.

    ``drops`` is the kernel's count of frames dropped on this socket (SO_RXQ_OVFL),
    as of the last frame received.
    """

    def __init__(self, sock: socket.socket, batch: int = 64) -> None:
        if _LIBC is None:
            raise OSError(errno.ENOSYS, "recvmmsg not available through ctypes")
        self.sock = sock
        self.fd = sock.fileno()
        self.batch = batch
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        try:
            sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
        except OSError:
            pass  # then drops stay 0 (the kernel drops silently)
        self.drops = 0
        self._frames = ctypes.create_string_buffer(CANFD_MTU * batch)
        self._control = ctypes.create_string_buffer(CONTROL_BYTES * batch)
        self._iov = (_IoVec * batch)()
        self._msgs = _mmsg_array(self._frames, self._iov, batch, CANFD_MTU)
        base_c = ctypes.addressof(self._control)
        for i in range(batch):
            self._msgs[i].msg_hdr.msg_control = base_c + i * CONTROL_BYTES
        self._fview = memoryview(self._frames).cast("B")
        self._ids = self._fview.cast("I")
        self._cview = memoryview(self._control).cast("B")
        self._recvmmsg: Callable[..., int] = _LIBC.recvmmsg
        self._recvmmsg.restype = ctypes.c_int
        # msg_controllen (in) and msg_len (out) of slot i, through flat views of the array:
        # ctypes attribute access costs a microsecond per field and frame
        size = ctypes.sizeof(_MMsgHdr)
        self._clen = memoryview(self._msgs).cast("B").cast("Q")
        self._clen_at = [(i * size + _MsgHdr.msg_controllen.offset) // 8 for i in range(batch)]
        for k in self._clen_at:
            self._clen[k] = CONTROL_BYTES
        self._used = 0

    def receive(self) -> int:
        """Read the frames pending (at most ``batch``) into the buffers; returns how many.

        Never blocks. Fewer than ``batch`` means the queue was empty when the call
        returned. Raises :class:`OSError` (ENETDOWN, ENODEV, ...) for a faulty link.
        Slots ``0 .. n-1`` then hold the frames, oldest first, until the next call.
        """
        clen, clen_at = self._clen, self._clen_at
        for i in range(self._used):  # the kernel wrote the used length into these
            clen[clen_at[i]] = CONTROL_BYTES
        n = self._recvmmsg(self.fd, self._msgs, self.batch, MSG_DONTWAIT, None)
        if n < 0:
            self._used = 0
            code = ctypes.get_errno()
            if code in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR):
                return 0
            raise OSError(code, os.strerror(code))
        self._used = n
        if n:
            self._control_of(n - 1)  # the drop counter, as of the newest frame
        return n

    def ids(self, n: int) -> list[int]:
        """The raw can_id (flags included) of slots ``0 .. n-1``, in one C-level slice."""
        return self._ids[0:n * _ID_STRIDE:_ID_STRIDE].tolist()

    def frame(self, i: int) -> RawFrame:
        """Slot ``i``: (kernel timestamp, raw can_id, data)."""
        fo = i * CANFD_MTU
        can_id, length = _FRAME_HEAD.unpack_from(self._fview, fo)
        return self._control_of(i), can_id, bytes(self._fview[fo + 8:fo + 8 + min(length, 64)])

    def _control_of(self, i: int) -> float:
        """Slot ``i``'s ancillary data: returns its timestamp, updates ``drops``."""
        cview, stamp = self._cview, 0.0
        co = i * CONTROL_BYTES
        end = co + min(self._clen[self._clen_at[i]], CONTROL_BYTES)
        while co + 16 <= end:
            clen, level, ctype = _CMSG_HEAD.unpack_from(cview, co)
            if level == socket.SOL_SOCKET:
                if ctype == SO_TIMESTAMPNS:
                    sec, nsec = _TIMESPEC.unpack_from(cview, co + 16)
                    stamp = sec + nsec * 1e-9
                elif ctype == SO_RXQ_OVFL:
                    self.drops = _U32.unpack_from(cview, co + 16)[0]
            if clen < 16:
                break
            co += (clen + 7) & ~7
        return stamp


class BatchSender:
    """``sendmmsg`` of classic CAN frames on one CAN_RAW socket, buffers allocated once.

    :meth:`send` returns how many of the frames the kernel took, from the first on; it
    raises :class:`OSError` only when it took none (then the error is the first
    frame's: ENOBUFS for a full transmit queue, ENETDOWN for a link that went down).
    """

    def __init__(self, sock: socket.socket, batch: int = 16) -> None:
        if _LIBC is None:
            raise OSError(errno.ENOSYS, "sendmmsg not available through ctypes")
        self.fd = sock.fileno()
        self.batch = batch
        self._frames = ctypes.create_string_buffer(CAN_MTU * batch)
        self._iov = (_IoVec * batch)()
        self._msgs = _mmsg_array(self._frames, self._iov, batch, CAN_MTU)
        self._view = memoryview(self._frames).cast("B")
        self._sendmmsg: Callable[..., int] = _LIBC.sendmmsg
        self._sendmmsg.restype = ctypes.c_int

    def send(self, frames: list[tuple[int, bytes, bool]]) -> int:
        """Send ``(can_id, data, extended)`` frames (at most ``batch`` of them), never blocking."""
        n = min(len(frames), self.batch)
        view, pack = self._view, _CAN_FRAME.pack_into
        for i in range(n):
            can_id, data, extended = frames[i]
            if extended:
                can_id = (can_id & CAN_EFF_MASK) | CAN_EFF_FLAG
            pack(view, i * CAN_MTU, can_id, len(data), data)
        sent = self._sendmmsg(self.fd, self._msgs, n, MSG_DONTWAIT)
        if sent < 0:
            code = ctypes.get_errno()
            raise OSError(code, os.strerror(code))
        return sent


def send_frame(sock: socket.socket, can_id: int, data: bytes, extended: bool = False) -> None:
    """One classic CAN frame, never blocking (OSError ENOBUFS/EAGAIN when the queue is full)."""
    if extended:
        can_id = (can_id & CAN_EFF_MASK) | CAN_EFF_FLAG
    sock.send(_CAN_FRAME.pack(can_id, len(data), data), MSG_DONTWAIT)


BATCH = 64  # frames per recvmmsg call
SEND_BATCH = 16  # frames per sendmmsg call (a tick sends 1-6)


def message(stamp: float, can_id: int, data: bytes) -> can.Message:
    """A received frame as python-can's Message (what the pipeline takes)."""
    return can.Message(
        timestamp=stamp,
        arbitration_id=can_id & CAN_EFF_MASK,
        is_extended_id=bool(can_id & CAN_EFF_FLAG),
        is_remote_frame=bool(can_id & CAN_RTR_FLAG),
        is_error_frame=bool(can_id & CAN_ERR_FLAG),
        dlc=len(data),
        data=data,
        check=False,
    )
