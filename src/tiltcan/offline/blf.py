"""BLF (Vector's binary logging format) as arrays, without python-can.

Facts of the format as python-can's ``can.io.blf`` reads and writes it: a 144-byte file
header (``LOGG``, sizes, object count, start and stop time as SYSTEMTIME in UTC), then
``LOBJ`` log containers (zlib-deflated or stored) whose contents are the objects, here
CAN_MESSAGE / CAN_MESSAGE2 with a v1 object header (48 bytes each). The reader takes the
canonical shape (what python-can and tiltcan write) and returns None for anything else,
which python-can then reads (the streaming path's reader, with its error text). The
writer makes the bytes python-can's ``BLFWriter`` makes for the same frames (the
equivalence tests compare the two): objects packed into one stream, cut into 128 KiB
containers, each deflated at zlib's default level.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import Iterator

import numpy as np

from tiltcan.offline.frames import FrameArrays

_FILE_HEADER = struct.Struct("<4sLBBBBBBBBQQLL8H8H")  # 72 bytes, padded to 144
_FILE_HEADER_SIZE = 144
_OBJ_BASE = struct.Struct("<4sHHLL")  # signature, header size, header version, object size, type
_CONTAINER = struct.Struct("<H6xL4x")  # compression method, uncompressed size
_OBJ_SIZE = 48  # base header 16 + v1 header 16 + CAN message 16
_LOG_CONTAINER = 10
_CAN_MESSAGE, _CAN_MESSAGE2 = 1, 86
_CONTAINER_BYTES = 128 * 1024  # uncompressed bytes per container
_APPLICATION_ID = 5  # python-can's
_TIME_ONE_NANS = 2
_UNIX_2000ISH = 631152000  # 1990-01-01: earlier stamps are not wall-clock times (SYSTEMTIME zero)


def _systemtime_to_timestamp(st: tuple[int, ...]) -> float:
    """SYSTEMTIME (year, month, weekday, day, hour, minute, second, ms) in UTC; 0 if invalid."""
    from datetime import datetime, timezone

    try:
        return datetime(st[0], st[1], st[3], st[4], st[5], st[6], st[7] * 1000, tzinfo=timezone.utc).timestamp()
    except ValueError:
        return 0


def _timestamp_to_systemtime(t: float | None) -> tuple[int, ...]:
    if t is None or t < _UNIX_2000ISH:
        return (0,) * 8
    from datetime import datetime, timezone

    d = datetime.fromtimestamp(round(t, 3), tz=timezone.utc)
    return (d.year, d.month, d.isoweekday() % 7, d.day, d.hour, d.minute, d.second, d.microsecond // 1000)


def read_blf(path: Path) -> FrameArrays | None:
    """The CAN frames of a canonical BLF file, or None (python-can reads it then)."""
    raw = path.read_bytes()
    if len(raw) < _FILE_HEADER.size:
        return None
    header = _FILE_HEADER.unpack_from(raw)
    if header[0] != b"LOGG" or header[1] < _FILE_HEADER.size:
        return None
    start = _systemtime_to_timestamp(header[14:22])
    rest = raw[header[1]:]
    chunks = []
    pos = 0
    while pos + 16 <= len(rest):
        sig, _hs, _hv, size, kind = _OBJ_BASE.unpack_from(rest, pos)
        if sig != b"LOBJ" or size < 32 or pos + size > len(rest):
            return None
        if kind == _LOG_CONTAINER:
            method = struct.unpack_from("<H", rest, pos + 16)[0]
            body = rest[pos + 32 : pos + size]
            if method == 0:
                chunks.append(body)
            elif method == 2:
                try:
                    chunks.append(zlib.decompressobj().decompress(body))
                except zlib.error:
                    return None
            else:
                return None
        pos += size + size % 4
    if pos != len(rest):
        return None
    blob = b"".join(chunks)
    if len(blob) % _OBJ_SIZE:
        return None
    return _decode(np.frombuffer(blob, dtype=np.uint8).reshape(-1, _OBJ_SIZE), start)


def _decode(objs: np.ndarray, start: float) -> FrameArrays | None:
    """Rows of 48-byte CAN_MESSAGE(2) objects as frames; None if any is of another shape."""
    n = objs.shape[0]
    if n == 0:
        return None
    head = objs[:, :16].copy().view("<u4")  # sig, hs|hv, size, type
    if not ((head[:, 0] == 0x4A424F4C) & (head[:, 1] == (1 << 16) | 32) & (head[:, 2] == _OBJ_SIZE)).all():
        return None
    if not np.isin(head[:, 3], (_CAN_MESSAGE, _CAN_MESSAGE2)).all():
        return None
    tflags = objs[:, 16:20].copy().view("<u4").ravel()
    ticks = objs[:, 24:32].copy().view("<u8").ravel()
    if ticks.max() >= 2**53:
        return None
    # python-can: float(Decimal(ticks) * 1e-5 or 1e-9) + start; an IEEE division by the
    # exact 1e5 / 1e9 is the same correctly rounded value
    t = np.where(tflags == 1, ticks / 1e5, ticks / 1e9) + start
    channel = objs[:, 32:34].copy().view("<u2").ravel().astype(np.int64) - 1
    mflags = objs[:, 34]
    dlc = objs[:, 35].astype(np.int64)
    can_id = objs[:, 36:40].copy().view("<u4").ravel().astype(np.int64)
    nbytes = np.minimum(dlc, 8)
    data = objs[:, 40:48].copy()
    data[np.arange(8) >= nbytes[:, None]] = 0
    return FrameArrays(t, can_id & 0x1FFFFFFF, (can_id & 0x80000000) != 0, np.zeros(n, dtype=bool),
                       (mflags & 0x80) != 0, nbytes, data, int(channel[0]))


def header_objects(path: Path) -> int | None:
    """The object count a BLF file's header states (python-can writes it on close), or None
    when the header is not a BLF's or says 0 (a writer that never closed)."""
    with path.open("rb") as f:
        raw = f.read(_FILE_HEADER.size)
    if len(raw) < _FILE_HEADER.size:
        return None
    header = _FILE_HEADER.unpack_from(raw)
    if header[0] != b"LOGG":
        return None
    return int(header[12]) or None


def iter_blf(path: Path, batch_bytes: int = 4 << 20) -> Iterator[FrameArrays | None]:
    """A canonical BLF file's frames, a few containers at a time (about ``batch_bytes`` of
    objects each), never the whole file in memory. Yields None, and stops, where the file
    stops being canonical: the frames yielded so far are python-can's first ones, and
    python-can's reader takes it from there (the caller skips those)."""
    with path.open("rb") as f:
        raw = f.read(_FILE_HEADER.size)
        if len(raw) < _FILE_HEADER.size:
            yield None
            return
        header = _FILE_HEADER.unpack_from(raw)
        if header[0] != b"LOGG" or header[1] < _FILE_HEADER.size:
            yield None
            return
        start = _systemtime_to_timestamp(header[14:22])
        f.seek(header[1])
        pending = bytearray()
        while True:
            base = f.read(16)
            if not base:
                break
            if len(base) < 16:
                yield None
                return
            sig, _hs, _hv, size, kind = _OBJ_BASE.unpack(base)
            if sig != b"LOBJ" or size < 32:
                yield None
                return
            body = f.read(size - 16)
            if len(body) < size - 16:
                yield None
                return
            f.read(size % 4)
            if kind == _LOG_CONTAINER:
                method = struct.unpack_from("<H", body, 0)[0]
                if method == 0:
                    pending += body[16:]
                elif method == 2:
                    try:
                        pending += zlib.decompressobj().decompress(body[16:])
                    except zlib.error:
                        yield None
                        return
                else:
                    yield None
                    return
            if len(pending) >= batch_bytes:
                whole = len(pending) - len(pending) % _OBJ_SIZE
                fa = _decode(np.frombuffer(bytes(pending[:whole]), dtype=np.uint8).reshape(-1, _OBJ_SIZE), start)
                if fa is None:
                    yield None
                    return
                del pending[:whole]
                yield fa
        if len(pending) % _OBJ_SIZE:
            yield None
            return
        if pending:
            fa = _decode(np.frombuffer(bytes(pending), dtype=np.uint8).reshape(-1, _OBJ_SIZE), start)
            yield fa
            if fa is None:
                return


def _channel_number(channel: object) -> int:
    """The BLF channel python-can's writer stores: an int or a name's trailing digits, +1
    (BLF counts from 1); 1 when there is none."""
    if isinstance(channel, int):
        return channel + 1
    if isinstance(channel, str):
        digits = len(channel) - len(channel.rstrip("0123456789"))
        if digits:
            return int(channel[-digits:]) + 1
    return 1


def blf_bytes(t: np.ndarray, fid: np.ndarray, data: np.ndarray, channel: object) -> bytes:
    """The file python-can's BLFWriter writes for these received, standard-ID, 8-byte data
    frames (``data`` uint8 [N, 8]) on ``channel``."""
    n = int(t.size)
    start = stop = None
    objs = np.zeros((n, _OBJ_SIZE), dtype=np.uint8)
    if n:
        start = int(float(t[0]) * 1000) / 1000  # python-can: the first stamp, truncated to ms
        stop = float(t[-1])
        ticks = np.maximum(((t - start) * 1e9).astype(np.int64), 0)  # int(): toward zero
        head = _OBJ_BASE.pack(b"LOBJ", 32, 1, _OBJ_SIZE, _CAN_MESSAGE) + struct.pack("<LHH", _TIME_ONE_NANS, 0, 0)
        objs[:, :24] = np.frombuffer(head, dtype=np.uint8)
        objs[:, 24:32] = ticks.astype("<u8").view(np.uint8).reshape(n, 8)
        objs[:, 32:34] = np.frombuffer(struct.pack("<H", _channel_number(channel)), dtype=np.uint8)
        objs[:, 34] = 0  # flags: a received data frame
        objs[:, 35] = 8  # dlc
        objs[:, 36:40] = fid.astype("<u4").view(np.uint8).reshape(n, 4)
        objs[:, 40:48] = data
    stream = objs.tobytes()
    out = [b""]  # the header, once the sizes are known
    uncompressed = _FILE_HEADER_SIZE
    for pos in range(0, len(stream), _CONTAINER_BYTES):
        chunk = stream[pos:pos + _CONTAINER_BYTES]
        packed = zlib.compress(chunk, -1)
        size = _OBJ_BASE.size + _CONTAINER.size + len(packed)
        out += [_OBJ_BASE.pack(b"LOBJ", _OBJ_BASE.size, 1, size, _LOG_CONTAINER),
                _CONTAINER.pack(2, len(chunk)), packed, bytes(size % 4)]
        uncompressed += _OBJ_BASE.size + _CONTAINER.size + len(chunk)
    file_size = sum(len(b) for b in out) + _FILE_HEADER_SIZE
    header = _FILE_HEADER.pack(b"LOGG", _FILE_HEADER_SIZE, _APPLICATION_ID, 0, 0, 0, 2, 6, 8, 1,
                               file_size, uncompressed, n, 0,
                               *_timestamp_to_systemtime(start), *_timestamp_to_systemtime(stop))
    out[0] = header + bytes(_FILE_HEADER_SIZE - _FILE_HEADER.size)
    return b"".join(out)
