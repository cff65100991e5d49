"""Decode input frames and encode output frames with the DBC, E2E included."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping, NamedTuple
from pathlib import Path

import can
import cantools
from cantools.database import Message

from tiltcan.errors import DatabaseError, FrameError
from tiltcan.resources import dbc_path
from tiltcan.wire import contract, e2e


class Decoded(NamedTuple):
    """One decoded frame: physical values; ``crc_ok``/``counter`` None without E2E."""

    name: str
    values: dict[str, float]
    counter: int | None
    crc_ok: bool | None


@dataclass(frozen=True, slots=True)
class _SignalLimits:
    name: str
    minimum: float
    maximum: float
    sna: float | None  # the physical value of the SNA raw value, if the signal has one

    @property
    def has_sna(self) -> bool:
        return self.sna is not None


_crc_ok = e2e.crc_ok
_isfinite = math.isfinite


def _not_finite(lim: "_SignalLimits") -> object:
    """What an output signal carries for nan/inf: SNA, else its minimum (else 0)."""
    if lim.has_sna:
        return contract.SNA
    return lim.minimum if math.isfinite(lim.minimum) else 0.0


def _clamped(clamps: tuple[tuple[str, float, float, object], ...], signals: dict[str, object]) -> dict[str, object]:
    out: dict[str, object] = {}
    for name, lo, hi, not_finite in clamps:
        if name not in signals:
            continue
        v = signals[name]
        if type(v) is str:
            out[name] = v
            continue
        x = float(v)  # type: ignore[arg-type]
        if not _isfinite(x):
            out[name] = not_finite
        elif x < lo:
            out[name] = lo
        elif x > hi:
            out[name] = hi
        else:
            out[name] = x
    return out


def _kind_problem(msg: can.Message) -> str:
    """Why a frame is not one of the DBC's data frames, in the order a receiver checks."""
    if msg.is_error_frame:
        return "error frame"
    if msg.is_remote_frame:
        return "remote frame"
    if msg.is_extended_id:
        return "extended (29-bit) ID"
    return "unknown ID"


def _e2e_names(message: Message) -> tuple[str | None, str | None]:
    names = {s.name for s in message.signals}
    crc, counter = f"{message.name}Crc", f"{message.name}Counter"
    return (crc if crc in names else None, counter if counter in names else None)


def _contract_problems(db: cantools.database.Database) -> list[str]:
    by_name = {m.name: m for m in db.messages}
    problems = []
    for stem, signals in {**contract.INPUT_MESSAGES, **contract.OUTPUT_MESSAGES}.items():
        if stem in contract.SPLITTABLE:
            frames = [m for n, m in by_name.items() if re.fullmatch(rf"{stem}[A-Z]?", n)]
        else:
            frames = [by_name[stem]] if stem in by_name else []
        if not frames:
            problems.append(f"message {stem} missing")
            continue
        present = {s.name for m in frames for s in m.signals}
        problems += [f"signal {stem}.{s} missing" for s in signals if s not in present]
        for m in frames:
            crc, counter = _e2e_names(m)
            if crc is None or counter is None:
                problems.append(f"message {m.name} lacks {m.name}Crc/{m.name}Counter")
    return problems


def load_database(path: Path | str | None = None) -> cantools.database.Database:
    """Load the DBC strictly and check it carries every contract name."""
    path = Path(path) if path is not None else dbc_path()
    try:
        db = cantools.database.load_file(str(path), strict=True)
    except FileNotFoundError as exc:
        raise DatabaseError(f"DBC {path}: no such file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise DatabaseError(f"DBC {path}: cannot read: {exc}") from exc
    except Exception as exc:  # cantools raises several unrelated parse error types
        raise DatabaseError(f"DBC {path}: not a valid DBC: {exc}") from exc
    problems = _contract_problems(db)
    if problems:
        raise DatabaseError(f"DBC {path}: does not implement the wire contract: {'; '.join(problems)}")
    return db


class Codec:
    """The DBC, with messages cached by ID and by name, and a counter per output."""

    def __init__(self, dbc: Path | str | None = None, ids: Mapping[str, int] | None = None) -> None:
        self.db = load_database(dbc)
        if ids:  # tiltcan's own IDs moved by the settings ([ids]): the E2E data ID follows the ID
            by_name = {m.name: m for m in self.db.messages}
            for name, fid in ids.items():
                if name not in by_name:
                    raise DatabaseError(f"DBC has no message {name} (ids.{name})")
                by_name[name].frame_id = fid
            self.db.refresh()
        self._by_id: dict[int, Message] = {m.frame_id: m for m in self.db.messages}
        self._by_name: dict[str, Message] = {m.name: m for m in self.db.messages}
        self._e2e = {m.name: _e2e_names(m) for m in self.db.messages}
        self._limits = {m.name: self._signal_limits(m) for m in self.db.messages}
        # Range-checked on decode: every signal but the E2E header (whose faults E2E counts).
        self._checked = {
            name: tuple(lim for lim in lims if lim.name not in self._e2e[name])
            for name, lims in self._limits.items()
        }
        self._counters: dict[str, int] = {}
        # Per frame ID, what decode needs, looked up once per frame.
        self._decoders = {
            m.frame_id: (
                m,
                m.decode if m.is_multiplexed() else m.decode_simple,  # simple: no multiplexer to resolve
                m.length,
                self._checked[m.name],
                self._e2e[m.name][0] is not None,
            )
            for m in self.db.messages
        }
        # Per message name, what encode needs: the message, its E2E signal names and, per
        # signal, (name, minimum, maximum, the value sent for nan/inf).
        self._encoders = {
            m.name: (m, *self._e2e[m.name], tuple((lim.name, lim.minimum, lim.maximum, _not_finite(lim))
                                                  for lim in self._limits[m.name]))
            for m in self.db.messages
        }

    @staticmethod
    def _signal_limits(message: Message) -> tuple[_SignalLimits, ...]:
        def sna(s) -> float | None:
            for raw, name in (s.choices or {}).items():
                if str(name) == contract.SNA:
                    return s.conversion.raw_to_scaled(raw, decode_choices=False)
            return None

        return tuple(
            _SignalLimits(
                s.name,
                -math.inf if s.minimum is None else float(s.minimum),
                math.inf if s.maximum is None else float(s.maximum),
                sna(s),
            )
            for s in message.signals
        )

    def message(self, name: str) -> Message:
        try:
            return self._by_name[name]
        except KeyError as exc:
            raise DatabaseError(f"DBC has no message {name}") from exc

    def message_by_id(self, frame_id: int) -> Message | None:
        return self._by_id.get(frame_id)

    # -- inputs -----------------------------------------------------------------

    def decode(self, msg: can.Message, check_values: bool = True, verify_e2e: bool = True) -> Decoded:
        """Decode one received frame; raises FrameError saying why it is unusable.

        Order, as a receiver must: the frame's shape (ID, DLC), then E2E, then the
        values. With ``verify_e2e``, a protected frame whose CRC is wrong comes back
        with ``crc_ok=False`` and no values (a garbage payload says nothing about
        range); without it no CRC is computed (``crc_ok`` None). With
        ``check_values`` (inputs), SNA and out-of-range values are errors; without it
        (reading outputs back), an SNA value is returned as ``math.nan``.
        """
        fid = msg.arbitration_id
        decoder = self._decoders.get(fid)
        if decoder is None or msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            raise FrameError(_kind_problem(msg), fid)
        message, decode, length, checked, protected = decoder
        data = msg.data
        if len(data) != length:
            raise FrameError(f"DLC {len(data)}, {message.name} has {length}", fid)
        counter = crc_ok = None
        if protected:
            counter = data[1] & 0x0F
            if verify_e2e:
                crc_ok = _crc_ok(fid, data)
                if not crc_ok:
                    return Decoded(message.name, {}, counter, False)
        try:
            values = decode(data, False, True)  # decode_choices=False, scaling=True
        except Exception as exc:  # cantools' decode errors have no common base
            raise FrameError(f"undecodable {message.name}: {exc}", fid) from exc
        for lim in checked:
            v = values[lim.name]
            if v == lim.sna:
                if check_values:
                    raise FrameError(f"{lim.name} is {contract.SNA}", fid)
                values[lim.name] = math.nan
            elif check_values and not lim.minimum <= v <= lim.maximum:
                raise FrameError(f"{lim.name}={v:g} outside [{lim.minimum:g}, {lim.maximum:g}]", fid)
        return Decoded(message.name, values, counter, crc_ok)

    # -- outputs ----------------------------------------------------------------

    def encode(
        self,
        name: str,
        signals: dict[str, object],
        timestamp: float,
        counter: int | None = None,
    ) -> can.Message:
        """One protected frame of message ``name``.

        The counter auto-increments per message (0..14) unless given; the CRC is
        computed after the payload is packed. Non-finite values become SNA, others
        are clamped to the DBC's range, so encoding never fails on a bad estimate.
        """
        try:
            message, crc_name, counter_name, clamps = self._encoders[name]
        except KeyError as exc:
            raise DatabaseError(f"DBC has no message {name}") from exc
        values = _clamped(clamps, signals)
        if counter_name is not None:
            if counter is None:
                counter = e2e.next_counter(self._counters.get(name, -1))
                self._counters[name] = counter
            values[counter_name] = counter
        if crc_name is not None:
            values[crc_name] = 0
        try:
            # _clamped has put every value inside the DBC range (or made it SNA), so
            # cantools' own range assertion (strict=True) would only repeat that check.
            data = bytearray(message.encode(values, strict=False, padding=False))
        except Exception as exc:  # cantools' encode errors have no common base
            raise FrameError(f"cannot encode {name}: {exc}", message.frame_id) from exc
        if crc_name is not None:
            e2e.protect(message.frame_id, data)
        return can.Message(
            timestamp=timestamp,
            arbitration_id=message.frame_id,
            is_extended_id=False,
            dlc=message.length,
            data=data,
        )
