"""tiltcan as a CiA 410 inclinometer on the ``canopen`` package's LocalNode.

The object dictionary is the shipped EDS (tiltcan410.eds); the SDO server, NMT slave,
heartbeat and EMCY producers are canopen's, run on :class:`ClockNetwork`. This module
adds what CiA 410 defines: 0x6010 slope (TiltAngle in 0x6000 units, inverted by
0x6011 bit 0), the preset 0x6012 as the set-zero (the mounting offset), 0x6013 the
resulting offset, TPDO1 by event timer or on SYNC in OPERATIONAL, store/restore.
"""

from __future__ import annotations

import logging
import math
import struct
from pathlib import Path

import can
import canopen
from canopen.objectdictionary import NUMBER_TYPES
from canopen.sdo import SdoAbortedError

from tiltcan.errors import TiltcanError
from tiltcan.profiles.canopen import store
from tiltcan.profiles.canopen.network import ClockNetwork
from tiltcan.profiles.settings import CANopenSettings
from tiltcan.profiles.view import DEGRADED, INIT, INVALID, MountControl, TiltView, next_on_grid

log = logging.getLogger(__name__)

EDS = Path(__file__).with_name("tiltcan410.eds")
SAVE, LOAD = 0x65766173, 0x64616F6C  # "save", "load" (CiA 301)
STORED = ("1017_00", "1800_02", "1800_05", "6000_00", "6011_00")  # TOML keys: index_sub, hex
NMT_OPERATIONAL, NMT_STOPPED = 5, 4
# SDO abort codes (CiA 301)
ABORT_COMMAND = 0x05040001
ABORT_OUT_OF_MEMORY = 0x05040005
ABORT_LENGTH_HIGH = 0x06070012
ABORT_LENGTH_LOW = 0x06070013
ABORT_NO_SUBINDEX = 0x06090011
ABORT_GENERAL = 0x08000000
ABORT_VALUE_RANGE = 0x06090030
ABORT_CANNOT_STORE = 0x08000020
ABORT_DEVICE_STATE = 0x08000022
MAX_SEGMENTED = 64  # bytes: no object here is longer
EMCY_GENERIC, EMCY_DEVICE_SPECIFIC = 0x1000, 0xFF00
REG_GENERIC, REG_MANUFACTURER = 0x01, 0x80
INPUT_BITS = {"pendulum": 0, "gyro": 1, "accel": 2, "speed": 3, "yaw": 4}


class CANopenDevice:
    def __init__(self, settings: CANopenSettings, axis: str, mount: MountControl, store_path: Path | None) -> None:
        self.settings = settings
        self.axis = axis
        self.mount = mount
        self.store_path = store_path
        self.network = ClockNetwork()
        self.node = canopen.LocalNode(settings.node_id, str(EDS))
        self.network.add_node(self.node)
        nid = settings.node_id
        self.sdo_rx, self.sdo_tx = 0x600 + nid, 0x580 + nid
        self.network.unsubscribe(self.sdo_rx, self.node.sdo.on_request)
        self.network.subscribe(self.sdo_rx, self._on_sdo)
        self.network.subscribe(0x80, self._on_sync)
        self.node.add_read_callback(self._read)
        self.node.add_write_callback(self._write)
        self._config_mount = mount.get()  # the configured offset: what 0x1011 restores
        self._view: TiltView | None = None
        self._booted = False
        self._next_tpdo = math.inf
        self._sync_count = 0
        self._segment: tuple[int, int] | None = None  # (declared size or -1, bytes received)
        self._error_register = 0
        self._emcy_state: tuple[int, int] = (0, 0)
        self.aborts: dict[int, int] = {}  # abort code -> times sent
        self._apply_store(first=True)

    # -- parameters -----------------------------------------------------------------
    def _od(self, index: int, sub: int = 0) -> int:
        obj = self.node.object_dictionary[index]
        obj = obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[sub]
        return obj.decode_raw(self.node.get_data(index, sub))

    def _put(self, index: int, sub: int, value: int) -> None:
        obj = self.node.object_dictionary[index]
        obj = obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[sub]
        self.node.data_store.setdefault(index, {})[sub] = obj.encode_raw(value)

    def _apply_store(self, first: bool = False) -> None:
        """Boot-time values: the settings, then what 0x1010 stored (the mounting zero too)."""
        s = self.settings
        self.node.data_store.clear()
        self._put(0x1017, 0, s.heartbeat_ms)
        self._put(0x1800, 5, s.event_timer_ms)
        self._put(0x6000, 0, s.resolution)
        mount, objects = store.load(self.store_path)
        for key, value in objects.items():
            if key in STORED:
                index, sub = (int(x, 16) for x in key.split("_"))
                self._put(index, sub, value)
        self.mount.set(self._config_mount if mount is None else mount)
        if mount is not None and first:
            log.info("CANopen: stored mounting offset %.4f deg from %s", mount, self.store_path)

    # -- values -----------------------------------------------------------------------
    def _scale(self) -> float:
        return self._od(0x6000) / 1000.0  # deg per unit

    def _sign(self) -> int:
        return -1 if self._od(0x6011) & 1 else 1

    def slope(self) -> int | None:
        v = self._view
        if v is None or not v.valid:
            return None
        raw = round(self._sign() * v.angle / self._scale())
        return max(-32768, min(32767, raw))

    def _read(self, index: int, subindex: int, od: object) -> int | None:
        if index == 0x6010:
            s = self.slope()
            if s is None:
                raise SdoAbortedError(ABORT_DEVICE_STATE)
            return s
        if index == 0x6013:
            return max(-32768, min(32767, round(-self._sign() * self.mount.get() / self._scale())))
        if index == 0x1001:
            return self._error_register
        return None

    def _write(self, index: int, subindex: int, od: object, data: bytes) -> None:
        value = od.decode_raw(data)  # type: ignore[attr-defined]
        if index == 0x6012:
            self._preset(value)
        elif index == 0x6000 and value not in (1, 10, 100, 1000):
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif index == 0x1800 and subindex == 2 and not (1 <= value <= 240 or value in (254, 255)):
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif index == 0x1800 and subindex == 5:
            self._next_tpdo = self._grid(value / 1000.0)
        elif index == 0x1010 and subindex == 1:
            self._store(value)
        elif index == 0x1011 and subindex == 1:
            self._restore(value)

    def _preset(self, value: int) -> None:
        """Set-zero: the offset that makes the slope read ``value`` now becomes the mounting offset."""
        v = self._view
        if v is None or not v.valid:
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        target = self._sign() * value * self._scale()  # the TiltAngle the preset asks for
        new = self.mount.get() + (v.angle - target)
        if abs(new) > 90.0:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        self.mount.set(new)
        self._view = TiltView(v.t, target, v.rate, v.status, v.missing, v.latency_s)
        log.info("CANopen: preset %d (%.4f deg): mounting offset %.4f deg (stored by 0x1010)", value, target, new)

    def _store(self, value: int) -> None:
        if value != SAVE or self.store_path is None:
            raise SdoAbortedError(ABORT_CANNOT_STORE)
        objects = {k: self._od(*(int(x, 16) for x in k.split("_"))) for k in STORED}
        try:
            store.save(self.store_path, self.mount.get(), objects)
        except TiltcanError as exc:
            log.error("CANopen: %s", exc)
            raise SdoAbortedError(ABORT_CANNOT_STORE) from exc

    def _restore(self, value: int) -> None:
        if value != LOAD or self.store_path is None:
            raise SdoAbortedError(ABORT_CANNOT_STORE)
        try:
            store.clear(self.store_path)  # CiA 301: the defaults apply after the next reset
        except TiltcanError as exc:
            log.error("CANopen: %s", exc)
            raise SdoAbortedError(ABORT_CANNOT_STORE) from exc

    # -- received frames ----------------------------------------------------------
    def wants(self, msg: can.Message) -> bool:
        return not msg.is_extended_id and msg.arbitration_id in (0x000, 0x080, self.sdo_rx)

    def on_frame(self, msg: can.Message) -> None:
        self.network.now = msg.timestamp
        cid, data = msg.arbitration_id, bytes(msg.data)
        if cid == 0x000:
            self._on_nmt(data)
        else:
            self.network.notify(cid, data, msg.timestamp)

    def _on_nmt(self, data: bytes) -> None:
        if len(data) != 2:
            return
        nmt = self.node.nmt
        before = nmt._state
        nmt.on_command(0, data, self.network.now)
        if nmt._state == 0:  # reset node / communication: the stored values, boot-up again
            nmt.stop_heartbeat()
            self._apply_store()
            self._boot()
        elif nmt._state != before:
            log.info("CANopen: NMT %s", nmt.state)
            if nmt._state == NMT_OPERATIONAL:
                self._next_tpdo = self._grid(self._od(0x1800, 5) / 1000.0)

    def _abort(self, data: bytes, code: int) -> None:
        initiate = bool(data) and data[0] & 0xE0 not in (0x00, 0x60)  # segments carry data, not an index
        index = int.from_bytes(data[1:3], "little") if initiate and len(data) >= 3 else 0
        sub = data[3] if initiate and len(data) >= 4 else 0
        self.aborts[code] = self.aborts.get(code, 0) + 1
        self.network.send_message(self.sdo_tx, struct.pack("<BHBL", 0x80, index, sub, code))

    def _on_sdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        """canopen's SDO server, behind the checks it does not make (frame length, segment sizes)."""
        if self.node.nmt._state == NMT_STOPPED:
            return  # no SDO in STOPPED (CiA 301)
        if len(data) != 8:
            self._abort(data, ABORT_COMMAND)
            return
        ccs = data[0] & 0xE0
        server = self.node.sdo
        if (ccs == 0xE0 or (ccs == 0x00 and self._segment is None)
                or (ccs == 0x60 and not server._buffer)):  # canopen's server fails on these before its first transfer
            self._abort(data, ABORT_COMMAND)
            return
        if ccs in (0x20, 0x40) and self._no_subindex(data):
            self._abort(data, ABORT_NO_SUBINDEX)  # canopen ignores the sub-index of a plain variable
            return
        if ccs == 0x20 and not data[0] & 0x02:  # initiate a segmented download
            size = struct.unpack_from("<L", data, 4)[0] if data[0] & 0x01 else -1
            limit = self._size_limit(data)
            if limit is not None and size > limit:
                self._abort(data, ABORT_LENGTH_HIGH)
                return
            self._segment = (size, 0)
        elif ccs == 0x00 and self._segment is not None:  # a download segment
            size, got = self._segment
            got += 7 - ((data[0] >> 1) & 0x7)
            if got > MAX_SEGMENTED or 0 <= size < got:
                self._segment = None
                self.aborts[ABORT_LENGTH_HIGH] = self.aborts.get(ABORT_LENGTH_HIGH, 0) + 1
                self.node.sdo.abort(ABORT_LENGTH_HIGH)
                return
            self._segment = None if data[0] & 0x01 else (size, got)
        before = self.network.outbox[-1:] if self.network.outbox else []
        try:
            server.on_request(can_id, data, timestamp)
        except (struct.error, TypeError, ValueError) as exc:  # its abort path itself failing: answer, never crash
            log.warning("CANopen: SDO request %s failed in the SDO server: %r", data.hex(), exc)
            self._abort(data, ABORT_GENERAL)
            return
        sent = self.network.outbox[-1:] if self.network.outbox else []
        if sent and sent != before and sent[0][2][0] == 0x80:
            code = struct.unpack_from("<L", sent[0][2], 4)[0]
            self.aborts[code] = self.aborts.get(code, 0) + 1

    def _no_subindex(self, data: bytes) -> bool:
        index, sub = struct.unpack_from("<HB", data, 1)
        obj = self.node.object_dictionary.get(index)
        return isinstance(obj, canopen.objectdictionary.ODVariable) and sub != 0

    def _size_limit(self, data: bytes) -> int | None:
        index, sub = struct.unpack_from("<HB", data, 1)
        try:
            obj = self.node._find_object(index, sub)
        except SdoAbortedError:
            return None  # canopen answers "object does not exist"
        if obj.data_type in NUMBER_TYPES:
            return len(obj) // 8
        return MAX_SEGMENTED

    def _on_sync(self, can_id: int, data: bytes, timestamp: float) -> None:
        if self.node.nmt._state != NMT_OPERATIONAL:
            return
        kind = self._od(0x1800, 2)
        if 1 <= kind <= 240:
            self._sync_count += 1
            if self._sync_count >= kind:
                self._sync_count = 0
                self._tpdo()

    # -- the tick -------------------------------------------------------------------
    def _boot(self) -> None:
        self.node.nmt.send_command(0x81)  # INITIALISING: canopen sends the boot-up (0x700 + id, 0)
        self.node.nmt.send_command(0x80)  # PRE-OPERATIONAL: canopen starts the heartbeat (0x1017)
        self._next_tpdo = math.inf
        self._emcy_state = (0, 0)
        self._error_register = 0
        log.info("CANopen: node %d booted, pre-operational, heartbeat %d ms", self.settings.node_id, self._od(0x1017))

    def poll(self, view: TiltView) -> None:
        self.network.now = view.t
        self._view = view
        if not self._booted:
            self._booted = True
            self.network.anchor = view.t
            self._boot()
        self._emcy(view)
        self.network.due(view.t)
        if self.node.nmt._state == NMT_OPERATIONAL and view.t >= self._next_tpdo - 1e-6:
            if self._od(0x1800, 2) >= 254:
                self._tpdo()
            self._next_tpdo = self._grid(self._od(0x1800, 5) / 1000.0)

    def _grid(self, period: float) -> float:
        """The event timer's next expiry, on the output grid (inf when 0: off)."""
        return next_on_grid(self.network.anchor, period, self.network.now) if period > 0 else math.inf

    def _tpdo(self) -> None:
        data = bytearray()
        for sub in range(1, self._od(0x1A00, 0) + 1):
            mapped = self._od(0x1A00, sub)
            index, subindex, bits = mapped >> 16, (mapped >> 8) & 0xFF, mapped & 0xFF
            if index == 0x6010:
                s = self.slope()
                data += struct.pack("<h", 0x7FFF if s is None else s)  # no valid slope: the error value
            else:
                data += self.node.get_data(index, subindex)[: bits // 8]
        self.network.send_message(self._od(0x1800, 1) & 0x7FF, bytes(data))

    def _emcy(self, view: TiltView) -> None:
        if view.status == INIT or self.node.nmt._state == NMT_STOPPED:
            return
        if view.status == INVALID:
            state = (EMCY_GENERIC, REG_GENERIC)
        elif view.status == DEGRADED:
            state = (EMCY_DEVICE_SPECIFIC, REG_MANUFACTURER)
        else:
            state = (0, 0)
        if state != self._emcy_state:
            self._emcy_state = state
            self._error_register = state[1]
            bits = sum(1 << INPUT_BITS[n] for n in view.missing if n in INPUT_BITS)
            self.node.emcy.send(state[0], state[1], bytes((bits, 0, 0, 0, 0)))
            log.warning("CANopen: EMCY 0x%04X, error register 0x%02X", *state) if state[0] else \
                log.info("CANopen: EMCY error reset")

    def next_due(self) -> float:
        t = self.network.next_due()
        if self.node.nmt._state == NMT_OPERATIONAL:
            t = min(t, self._next_tpdo)
        return t if self._booted else math.inf  # the first tiltcan tick boots the node

    def take(self) -> list[tuple[float, int, bytes]]:
        return self.network.take()
