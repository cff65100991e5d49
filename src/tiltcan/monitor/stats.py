"""What the monitor knows about the bus: statistics over the frames it received.

Pure: frames go in with :meth:`BusStats.feed`, a :class:`Snapshot` comes out of
:meth:`BusStats.snapshot`; the caller supplies every time (``now``, from an injected
clock), nothing here reads a clock, a bus or a terminal. Everything is driven by the
DBC: a message or signal added to it appears without a change here.

* cycle time: from the frames' own (kernel) timestamps over the last ``window_s``: the
  median interval, against the message's ``GenMsgCycleTime`` (a stall shows in the
  longest interval and the rate, frames per second, instead of moving the median);
* E2E: CRC failures, alive-counter gaps (frames lost, whole laps of 15 added back
  from the time gap when the cycle time is known), repeated and invalid counters;
* counters (unsigned integer signals such as DiagFramesLost): their rate of change
  per second over ``window_s``;
* TiltEstimate's angle and rate over the last ``history_s`` (for a sparkline).
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import can
from cantools.database import Message, Signal

from tiltcan.errors import FrameError
from tiltcan.wire import Codec, contract
from tiltcan.wire.e2e import CounterTracker, CounterVerdict, crc_ok

OUTPUT_SENDER = "TILTCAN"
GROUPS = ("TiltEstimate", "TiltAlgorithms", "TiltDiag", "TiltParams", "inputs", "other")
HISTORY_SIGNALS = ("TiltAngle", "TiltRate")


def group_of(message: Message) -> str:
    """The view's group of a message: its contract stem (``TiltDiagC`` -> TiltDiag), inputs, other."""
    for stem in contract.OUTPUT_MESSAGES:
        if re.fullmatch(rf"{stem}[A-Z]?", message.name):
            return stem
    if not message.senders or message.senders[0] != OUTPUT_SENDER:
        return "inputs"
    return "other"


def signal_kind(message: Message, signal: Signal) -> str:
    """e2e (CRC/counter), flag (1 bit), counter (unsigned integer, >= 8 bits), enum, or value."""
    if signal.name in (f"{message.name}Crc", f"{message.name}Counter"):
        return "e2e"
    choices = {str(v) for v in (signal.choices or {}).values()}
    if choices - {contract.SNA}:
        return "enum"
    if signal.length == 1:
        return "flag"
    if (not signal.is_signed and signal.length >= 8 and signal.conversion.scale == 1
            and signal.conversion.offset == 0):
        return "counter"
    return "value"


@dataclass(frozen=True)
class SignalRow:
    message: str
    name: str
    kind: str
    value: float | None     # None: never received; nan: SNA
    text: str               # value as shown: a choice name, SNA, or the number
    unit: str
    rate_per_s: float | None = None  # counters: change per second over the window


@dataclass(frozen=True)
class MessageRow:
    frame_id: int
    name: str
    group: str
    sender: str
    frames: int
    period_ms: float | None       # measured period: the median interval over the window
    expected_ms: float | None     # GenMsgCycleTime
    max_gap_ms: float | None      # longest interval within the window
    crc_errors: int
    lost: int                     # frames missing according to the alive counter
    repeated: int
    invalid_counter: int
    undecodable: int
    age_s: float | None           # time since the last frame was received (None: never)

    rate_hz: float | None = None  # frames per second over the window: (frames - 1) / span

    @property
    def deviation(self) -> float | None:
        """(measured - expected) / expected, when both are known."""
        if self.period_ms is None or not self.expected_ms:
            return None
        return (self.period_ms - self.expected_ms) / self.expected_ms


@dataclass(frozen=True)
class Snapshot:
    now: float
    elapsed_s: float
    frames: int
    unknown_frames: int
    error_frames: int
    tiltcan_age_s: float | None   # since tiltcan's last frame (None: never seen)
    tiltcan_present: bool
    messages: tuple[MessageRow, ...]
    signals: dict[str, tuple[SignalRow, ...]]  # by group, DBC order
    history: dict[str, tuple[tuple[float, ...], tuple[float, ...]]]  # name -> (t, value), t in frame time
    profiles: tuple[str, ...] = ()  # the J1939/CANopen profile frames seen, decoded (tiltcan.monitor.profiles)

    def message(self, name: str) -> MessageRow:
        return next(m for m in self.messages if m.name == name)

    def signal(self, name: str) -> SignalRow:
        return next(s for rows in self.signals.values() for s in rows if s.name == name)


@dataclass
class _Message:
    message: Message
    group: str
    kinds: dict[str, str]
    expected_s: float | None
    tracker: CounterTracker = field(default_factory=CounterTracker)
    stamps: deque = field(default_factory=deque)   # frame timestamps within the window
    frames: int = 0
    crc_errors: int = 0
    lost: int = 0
    repeated: int = 0
    invalid_counter: int = 0
    undecodable: int = 0
    last_stamp: float | None = None
    last_rx: float | None = None
    values: dict[str, float] = field(default_factory=dict)
    counter_history: dict[str, deque] = field(default_factory=dict)
    protected: bool = False   # carries E2E (CRC + alive counter)
    eager: bool = False       # decode every frame (counters' rates, the sparkline), else only the latest
    pending: can.Message | None = None


class BusStats:
    """Statistics over the frames of one bus, decoded with ``codec``'s DBC."""

    def __init__(self, codec: Codec | None = None, window_s: float = 2.0, history_s: float = 10.0,
                 absent_after_s: float = 1.0) -> None:
        self.codec = codec or Codec()
        self.window_s = window_s
        self.history_s = history_s
        self.absent_after_s = absent_after_s
        self._by_id: dict[int, _Message] = {}
        for m in sorted(self.codec.db.messages, key=lambda m: m.frame_id):
            cycle = m.cycle_time
            kinds = {s.name: signal_kind(m, s) for s in m.signals}
            self._by_id[m.frame_id] = _Message(
                m, group_of(m), kinds, cycle / 1000.0 if cycle else None,
                protected="e2e" in kinds.values(),
                eager="counter" in kinds.values() or any(n in HISTORY_SIGNALS for n in kinds),
            )
        self.history: dict[str, deque] = {n: deque() for n in HISTORY_SIGNALS}
        self.frames = 0
        self.unknown_frames = 0
        self.error_frames = 0
        self.started: float | None = None
        self.tiltcan_rx: float | None = None
        from tiltcan.monitor.profiles import ProfileWatch

        self.profiles = ProfileWatch()

    def start(self, now: float) -> None:
        """The monitoring began at ``now`` (elapsed time counts from here, not from the first frame)."""
        if self.started is None:
            self.started = now

    def feed(self, msg: can.Message, now: float) -> None:
        """One received frame; ``now`` is when it was received (the injected clock)."""
        if self.started is None:
            self.started = now
        self.frames += 1
        if msg.is_error_frame:
            self.error_frames += 1
            return
        state = None if msg.is_extended_id or msg.is_remote_frame else self._by_id.get(msg.arbitration_id)
        if state is None:
            if not msg.is_remote_frame and self.profiles.feed(msg):
                return
            self.unknown_frames += 1
            return
        t = msg.timestamp
        state.frames += 1
        state.last_rx = now
        if state.message.senders and state.message.senders[0] == OUTPUT_SENDER:
            self.tiltcan_rx = now
        elapsed = None if state.last_stamp is None else t - state.last_stamp
        state.last_stamp = t
        state.stamps.append(t)
        while state.stamps and state.stamps[0] < t - self.window_s:
            state.stamps.popleft()
        data = msg.data
        if len(data) != state.message.length:
            state.undecodable += 1
            return
        if state.protected:
            if not crc_ok(msg.arbitration_id, data):
                state.crc_errors += 1
                return
            frames_elapsed = elapsed / state.expected_s if elapsed is not None and state.expected_s else None
            verdict = state.tracker.update(data[1] & 0x0F, frames_elapsed)
            if verdict.verdict is CounterVerdict.JUMP:
                state.lost += verdict.lost
            elif verdict.verdict is CounterVerdict.REPEATED:
                state.repeated += 1
            elif verdict.verdict is CounterVerdict.INVALID:
                state.invalid_counter += 1
        if state.eager:
            self._decode(state, msg)
        else:
            state.pending = msg  # decoded when a snapshot needs its values

    def _decode(self, state: _Message, msg: can.Message) -> None:
        try:
            decoded = self.codec.decode(msg, check_values=False, verify_e2e=False)
        except FrameError:
            state.undecodable += 1
            return
        t = msg.timestamp
        state.values.update(decoded.values)
        for name, value in decoded.values.items():
            kind = state.kinds.get(name)
            if kind == "counter":
                h = state.counter_history.setdefault(name, deque())
                h.append((t, value))
                while len(h) > 2 and h[0][0] < t - self.window_s:
                    h.popleft()
            if name in self.history:
                h = self.history[name]
                h.append((t, value))
                while h and h[0][0] < t - self.history_s:
                    h.popleft()

    # -- the snapshot ---------------------------------------------------------------
    def snapshot(self, now: float) -> Snapshot:
        for state in self._by_id.values():
            if state.pending is not None:
                msg, state.pending = state.pending, None
                self._decode(state, msg)
        rows = tuple(self._row(s, now) for s in self._by_id.values())
        signals: dict[str, list[SignalRow]] = {g: [] for g in GROUPS}
        for s in self._by_id.values():
            for sig in s.message.signals:
                kind = s.kinds[sig.name]
                if kind != "e2e":
                    signals[s.group].append(self._signal_row(s, sig, kind))
        age = None if self.tiltcan_rx is None else now - self.tiltcan_rx
        return Snapshot(
            now=now,
            elapsed_s=0.0 if self.started is None else now - self.started,
            frames=self.frames,
            unknown_frames=self.unknown_frames,
            error_frames=self.error_frames,
            tiltcan_age_s=age,
            tiltcan_present=age is not None and age <= self.absent_after_s,
            messages=rows,
            signals={g: tuple(v) for g, v in signals.items() if v},
            history={n: (tuple(t for t, _ in h), tuple(v for _, v in h)) for n, h in self.history.items()},
            profiles=self.profiles.summary(),
        )

    def _row(self, s: _Message, now: float) -> MessageRow:
        stamps = s.stamps
        period = max_gap = rate = None
        if len(stamps) >= 2:
            intervals = sorted(b - a for a, b in zip(stamps, list(stamps)[1:]))
            n = len(intervals)
            median = intervals[n // 2] if n % 2 else 0.5 * (intervals[n // 2 - 1] + intervals[n // 2])
            period, max_gap = 1000.0 * median, 1000.0 * intervals[-1]
            span = stamps[-1] - stamps[0]
            rate = (len(stamps) - 1) / span if span > 0 else None
        m = s.message
        return MessageRow(
            frame_id=m.frame_id, name=m.name, group=s.group, sender=m.senders[0] if m.senders else "",
            frames=s.frames, period_ms=period, expected_ms=None if s.expected_s is None else 1000.0 * s.expected_s,
            max_gap_ms=max_gap, crc_errors=s.crc_errors, lost=s.lost, repeated=s.repeated,
            invalid_counter=s.invalid_counter, undecodable=s.undecodable,
            age_s=None if s.last_rx is None else now - s.last_rx, rate_hz=rate,
        )

    @staticmethod
    def _signal_row(s: _Message, sig: Signal, kind: str) -> SignalRow:
        value = s.values.get(sig.name)
        rate = None
        if kind == "counter":
            h = s.counter_history.get(sig.name)
            if h and len(h) >= 2 and h[-1][0] > h[0][0]:
                rate = (h[-1][1] - h[0][1]) / (h[-1][0] - h[0][0])
        return SignalRow(s.message.name, sig.name, kind, value, _text(sig, value), sig.unit or "", rate)


def _text(sig: Signal, value: float | None) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isnan(value):
        return contract.SNA
    for raw, name in (sig.choices or {}).items():
        if raw == value and str(name) != contract.SNA:
            return str(name)
    scale = sig.conversion.scale
    if scale == 1 and float(value).is_integer():
        return str(int(value))
    decimals = max(0, -int(math.floor(math.log10(abs(scale))))) if scale else 3
    return f"{value:.{decimals}f}"


def truth_error(snapshot: Snapshot, truth: Callable[[float], float]) -> float | None:
    """TiltAngle's last value minus ``truth`` at its timestamp (the demo's live comparison)."""
    t, v = snapshot.history.get("TiltAngle", ((), ()))
    if not t or math.isnan(v[-1]):
        return None
    return v[-1] - truth(t[-1])
