"""The one pipeline: frames in, output frames out. No sockets, no files, no clocks.

    frames -> decode + E2E check -> input store (deadlines) -> estimators
           -> encode + E2E -> frames

``tiltcan process`` drives it with a log's timestamps, ``tiltcan run`` with a
fixed-rate scheduler, ``tiltcan demo`` with a simulation; all three share this class.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
from pathlib import Path
from typing import Callable, Iterable, Iterator

import can

from typing import TYPE_CHECKING
from tiltcan.errors import FrameError
from tiltcan.estimation import EstimatorBank, Estimates, requires
from tiltcan.pipeline.diagnostics import Counters, saturate
from tiltcan.pipeline.inputs import INPUT_MESSAGE, InputStore
from tiltcan.pipeline.schedule import OutputSchedule
from tiltcan.pipeline import turn as turn_diag
from tiltcan.supervision import supervisor as _supervision
from tiltcan.wire import Codec
from tiltcan.pipeline.tables import ALGORITHM_SIGNALS as _ALGORITHM_SIGNALS
from tiltcan.pipeline.tables import USED_INPUTS as _USED_INPUTS
from tiltcan.pipeline.tables import output_periods
from tiltcan.wire.contract import TILT_STATUS
from tiltcan.wire.e2e import CounterVerdict
from tiltcan.pipeline.inputs import own_checks
from tiltcan.vehicle.decode import TOTAL as REJECTED_TOTAL, Rejected, VehicleRole
from tiltcan.vehicle.wiring import wiring
from tiltcan import profiles as _profiles

if TYPE_CHECKING:
    from tiltcan.config import Settings

_BITS16 = 16
_BITS8 = 8
_isfinite = math.isfinite
log = logging.getLogger(__name__)
_VALUE = re.compile(r"=\S+ ")  # "PotAngle=-1493.72 outside [-180, 180]" -> "PotAngle outside [-180, 180]"


class Pipeline:
    """Timestamped frames in; timestamped, protected output frames out."""

    def __init__(
        self, settings: Settings, codec: Codec | None = None, supervision: _supervision.SupervisionIO | None = None,
        profile_store: Path | None = None,
    ) -> None:
        self.wiring = wiring(settings)
        self.codec = codec if codec is not None else Codec(ids=self.wiring.moved)
        self._decode = self.codec.decode
        self.settings = settings
        self.counters = Counters()
        self.reasons: dict[str, int] = {}  # why frames were rejected, for reports
        self.inputs = InputStore(settings.inputs)
        self.bank = EstimatorBank(settings.estimation)
        self._supervision_io = supervision
        self.supervisor = _supervision.build(settings, self.bank, supervision)  # None unless enabled
        imap = self.input_map = self.wiring.input_map.fresh()
        self._input_of_id = {
            self.codec.message(INPUT_MESSAGE[name]).frame_id: name for name in imap.own
        }
        # the kernel filters of ``run``: tiltcan's input frames and the vehicle messages mapped
        self.kernel_filters = imap.kernel_filters()
        self.input_ids = frozenset(self._input_of_id) | frozenset(
            r.frame_id for r in imap.vehicle.values() if not r.extended)
        self.extended_inputs = any(r.extended for r in imap.vehicle.values())
        self._sinks = sinks = {"pendulum": self._to_pendulum, "gyro": self._to_gyro, "accel": self._to_accel,
                               "pot": self._to_pot, "speed": self._to_speed, "yaw": self._to_yaw}
        # Per input ID: (input name, its state, where its values go), one lookup per frame.
        self._routes = {fid: (n, self.inputs[n], sinks[n]) for fid, n in self._input_of_id.items()}
        self._vehicle = imap.vehicle_routes if imap.vehicle else None
        # Frames due together go out in CAN priority order (lowest ID first), as the bus
        # would arbitrate them: TiltEstimate first, never queued behind diagnostics.
        self.schedule = OutputSchedule(self._periods(settings), {m.name: m.frame_id for m in self.codec.db.messages})
        self._builders: dict[str, Callable[[Estimates], dict[str, object]]] = {}
        for name in (s.name for s in self.schedule.slots):
            self._builders[name] = self._builder_for(name)
        self._needed, self._optional = self._roles(settings)
        self.status = TILT_STATUS["INIT"]
        self._initialised = False
        self._asin_latched = False
        self._missing_now: frozenset[str] = frozenset(INPUT_MESSAGE)
        self._primary_now = math.nan
        self.last_pot = math.nan  # the rig's reference tilt, deg (not an estimator input)
        self._turn_state = 0  # DiagTurnCompensation (tiltcan.pipeline.turn)
        # Set by the live loop (tiltcan.live.load): shedding input makes OK DEGRADED; its
        # load figures (frames/s, CPU %, p99 tick lateness ms) go out in TiltDiagC.
        self.shedding = False
        self.live_load: tuple[float, float, float] = (math.nan, math.nan, math.nan)
        # Output profiles (tiltcan.profiles): None unless J1939 or CANopen is on, then fed each tick
        self._mount_override: float | None = None  # a CANopen preset (set-zero) or its stored value
        self._send_own = settings.profiles.tiltcan
        self.due_count = 0  # frames of the last tick before the rest of its work (tick_iter)
        self.profiles = _profiles.build(settings.profiles, self._mount_control(), profile_store)

    # -- configuration -----------------------------------------------------------

    def _periods(self, settings: Settings) -> dict[str, float]:
        return output_periods(self.codec.db.messages, settings.outputs)

    def _roles(self, settings: Settings) -> tuple[frozenset[str], frozenset[str]]:
        """Inputs the primary needs and the optional ones; caches each estimator's inputs."""
        self._requires = {name: requires(name, settings.estimation) for name in _ALGORITHM_SIGNALS.values()}
        needed = requires(settings.estimation.primary, settings.estimation)
        return needed, _USED_INPUTS - needed

    def _mount_control(self) -> _profiles.MountControl:
        return _profiles.MountControl(lambda: self.settings.estimation.mount_offset, self._set_mount)

    def _set_mount(self, offset: float) -> None:
        """The mounting offset from a profile (CANopen 0x6012): kept across reloads."""
        self._mount_override = offset
        self.settings = dataclasses.replace(
            self.settings, estimation=dataclasses.replace(self.settings.estimation, mount_offset=offset))
        self.bank.reload(self.settings.estimation)

    def reload(self, settings: Settings) -> None:
        """New settings without losing the schedule, the counters or filter state."""
        if settings.profiles != self.settings.profiles:
            log.warning("reload: [profiles] changes need a restart; keeping the running profiles")
            settings = dataclasses.replace(settings, profiles=self.settings.profiles)
        if self._mount_override is not None:
            settings = dataclasses.replace(
                settings, estimation=dataclasses.replace(settings.estimation, mount_offset=self._mount_override))
        old, self.settings = self.settings, settings
        self.inputs.reconfigure(settings.inputs)
        self.supervisor, estimation = _supervision.reconcile(
            self.supervisor, old, settings, self.bank, self._supervision_io)
        self.bank.reload(estimation)
        self.schedule.set_periods(self._periods(settings))
        self._needed, self._optional = self._roles(settings)

    # -- inputs ------------------------------------------------------------------

    def _reject(self, counter: str, reason: str) -> None:
        setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        self.reasons[reason] = self.reasons.get(reason, 0) + 1

    def feed(self, msg: can.Message) -> None:
        """Take one received frame; bad frames are counted, never raised."""
        counters = self.counters
        counters.frames_in += 1
        if msg.is_error_frame:
            self.note_bus_error(msg)
            return
        route = self._routes.get(msg.arbitration_id)
        if route is None or msg.is_extended_id:
            if self._vehicle is not None:
                vehicle = self._vehicle(msg.arbitration_id, msg.is_extended_id)
                if vehicle:
                    for role in vehicle:
                        self._feed_vehicle(msg, role)
                    return
            if self.profiles is None or not self.profiles.on_frame(msg):
                counters.ignored_frames += 1
            return
        name, state, sink = route
        t = msg.timestamp
        if not self._stamped(name, t):
            return
        crc_on, counter_on = own_checks(state.settings)
        try:
            decoded = self._decode(msg, True, crc_on)  # shape, then E2E, then values
        except FrameError as exc:
            # the kind of fault, not its value: a garbage flood must not grow ``reasons`` without bound
            self._reject("invalid_frames", f"{name}: {_VALUE.sub(' ', exc.reason.split(':')[0])}")
            return
        if counter_on:
            if decoded.crc_ok is False:
                self._reject("e2e_errors", f"{name}: bad CRC")
                counters.input_checksum += 1
                return
            if decoded.counter is not None:
                period = state.period  # nan until known: then no elapsed-time estimate
                elapsed = (t - state.last_time) / period if period > 0.0 else None
                result = state.counter.update(decoded.counter, elapsed)
                if result.verdict is CounterVerdict.REPEATED or result.verdict is CounterVerdict.INVALID:
                    self._reject("e2e_errors", f"{name}: counter {result.verdict.value}")
                    counters.input_counter += 1
                    return
                counters.frames_lost += result.lost
        # after the counter: a frame received with a bad timestamp was not lost
        if state.frames and t < state.last_time:
            self._reject("invalid_frames", f"{name}: timestamp went back")
            return
        state.accept(t)
        counters.inputs_used += 1
        sink(t, decoded.values)

    def _stamped(self, name: str, t: float) -> bool:
        """An input frame's timestamp is finite (else it is counted invalid); the first such
        frame starts the output schedule."""
        if not _isfinite(t):
            self._reject("invalid_frames", f"{name}: timestamp not finite")
            return False
        if self.schedule.started is None:
            self.schedule.start(t)
        return True

    def _feed_vehicle(self, msg: can.Message, role: VehicleRole) -> None:
        """A frame of a vehicle message the input map names: its checks, then the role's values."""
        name = role.role
        state = self.inputs[name]
        t = msg.timestamp
        if not self._stamped(name, t):
            return
        if msg.is_remote_frame:
            self._reject("invalid_frames", f"{name}: remote frame")
            return
        try:
            values, lost = role.decode(msg, state.period)
        except Rejected as exc:
            counters = self.counters
            setattr(counters, exc.counter, getattr(counters, exc.counter) + 1)
            total = REJECTED_TOTAL[exc.counter]
            if total is not None:
                setattr(counters, total, getattr(counters, total) + 1)
            self.reasons[exc.reason] = self.reasons.get(exc.reason, 0) + 1
            return
        self.counters.frames_lost += lost
        if state.frames and t < state.last_time:
            self._reject("invalid_frames", f"{name}: timestamp went back")
            return
        state.accept(t)
        self.counters.inputs_used += 1
        self._sinks[name](t, values)

    def _to_pendulum(self, t: float, v: dict[str, float]) -> None:
        self.bank.on_pendulum(t, v["PendulumAngle"])

    def _to_gyro(self, t: float, v: dict[str, float]) -> None:
        self.bank.on_gyro(t, v["GyroRate"])

    def _to_accel(self, t: float, v: dict[str, float]) -> None:
        self.bank.on_accel(t, v["AccelX"], v["AccelY"])

    def _to_pot(self, t: float, v: dict[str, float]) -> None:
        self.last_pot = v["PotAngle"]

    def _to_speed(self, t: float, v: dict[str, float]) -> None:
        self.bank.on_speed(t, v["VehicleSpeed"])

    def _to_yaw(self, t: float, v: dict[str, float]) -> None:
        self.bank.on_yaw(t, v["YawRate"])

    # -- bus events from the live loop -----------------------------------------------

    def note_overrun(self, ticks: int = 1) -> None:
        self.counters.loop_overruns += ticks

    def note_bus_error(self, msg: can.Message | None = None) -> None:
        self.counters.bus_errors += 1

    def note_tx_dropped(self, frames: int = 1) -> None:
        self.counters.tx_dropped += frames

    def note_shed(self, frames: int, can_ids: Iterable[int] = ()) -> None:
        """``frames`` input frames were shed; the alive counters of ``can_ids`` restart,
        so the gap the live loop made is counted once, as shed, not again as lost."""
        self.counters.frames_shed += frames
        for can_id in can_ids:
            route = self._routes.get(can_id)
            if route is not None:
                route[1].counter.reset()

    # -- outputs -----------------------------------------------------------------

    def start(self, t0: float) -> None:
        """Start the output schedule at ``t0`` (the first frame or tick does it too)."""
        self.schedule.start(t0)

    def next_due(self) -> float:
        if self.profiles is None:
            return self.schedule.next_due()
        return min(self.schedule.next_due(), self.profiles.next_due())

    def take_profile_frames(self) -> list[can.Message]:
        """Answers to received frames (J1939 Requests, SDO...), to send at once (the live loop)."""
        return self.profiles.take_pending() if self.profiles is not None else []

    def tick(self, now: float) -> list[can.Message]:
        """Every output frame due at or before ``now``, each stamped with its due time,
        in priority order (lowest CAN ID first)."""
        return list(self.tick_iter(now))

    def tick_iter(self, now: float) -> Iterator[can.Message]:
        """:meth:`tick`, encoding each frame only when the caller takes it: the live loop
        sends TiltEstimate before the frames due with it are encoded. The schedule, the
        status and the snapshot of the estimates are taken here, at once; live supervision's
        slice runs once the caller has taken the last frame (after they are sent)."""
        self.schedule.start(now)
        due = self.schedule.take_due(now)
        # how many of the frames come before the rest of the tick's work (the live loop sends
        # them in one call, then takes the rest: live supervision's slice, the profiles' frames)
        self.due_count = len(due) if self.profiles is None or self._send_own else 0
        if self.profiles is not None:
            return self._with_profiles(due, now)
        if not due:
            return iter(())
        est = self.bank.estimates()
        self._update_status(max(t for t, _ in due), est)
        if self.bank.take_asin_saturated():
            self._asin_latched = True
        return self._encode_due(due, est, now)

    def _with_profiles(self, due: list[tuple[float, str]], now: float) -> Iterator[can.Message]:
        """tiltcan's frames (unless ``profiles.tiltcan`` is off), then the profiles' of this tick."""
        est = self.bank.estimates()
        t = max(t for t, _ in due) if due else now
        self._update_status(t, est)
        if due and self.bank.take_asin_saturated():
            self._asin_latched = True
        for msg in self._encode_due(due, est, now) if due else ():
            if self._send_own:
                yield msg
        yield from self.profiles.poll(self._view(t, est))  # type: ignore[union-attr]

    def _view(self, t: float, est: Estimates) -> _profiles.TiltView:
        sig = self._estimate_signals(est)
        latency = math.nan
        states = [self.inputs[n] for n in self._needed]
        if states and all(s.seen for s in states):
            latency = max(0.0, t - min(s.last_time for s in states))
        return _profiles.TiltView(t, float(sig["TiltAngle"]), float(sig["TiltRate"]), int(sig["TiltStatus"]),
                                  self._missing_now & _USED_INPUTS, latency)

    def _encode_due(self, due: list[tuple[float, str]], est: Estimates, now: float) -> Iterator[can.Message]:
        encode, builders, counters = self.codec.encode, self._builders, self.counters
        for t_due, name in due:
            msg = encode(name, builders[name](est), t_due)
            counters.frames_out += 1
            yield msg
        if self.supervisor is not None:
            self.supervisor.on_tick(now)  # one slice of an update, a window, or a finished update applied

    def _missing(self, now: float) -> frozenset[str]:
        return self.inputs.missing(now, self.schedule.started if self.schedule.started is not None else now)

    def _update_status(self, now: float, est: Estimates) -> None:
        self._missing_now = self._missing(now)
        self._primary_now = primary = est.value(self.settings.estimation.primary)
        self._turn_state, turn_degraded = turn_diag.turn_state(
            self.settings.estimation.turn, self.bank.turn, self._missing_now)
        if self.bank.turn is not None:  # implausible speed / yaw samples, counted by kind
            self.reasons.update(turn_diag.reasons(self.bank.turn))
        needed_seen = all(self.inputs[n].seen for n in self._needed)
        if not self._initialised:
            if needed_seen and math.isfinite(primary):
                self._initialised = True
            else:
                self.status = TILT_STATUS["INIT"]
                return
        if self._needed & self._missing_now or not math.isfinite(primary):
            self.status = TILT_STATUS["INVALID"]
        elif self._optional & self._missing_now or turn_degraded or self.shedding:
            self.status = TILT_STATUS["DEGRADED"]
        else:
            self.status = TILT_STATUS["OK"]

    def _available(self, estimator: str) -> bool:
        return not (self._requires[estimator] & self._missing_now)

    def _builder_for(self, name: str) -> Callable[[Estimates], dict[str, object]]:
        if name == "TiltEstimate":
            return self._estimate_signals
        if name.startswith("TiltAlgorithms"):
            pairs = [(s.name, _ALGORITHM_SIGNALS[s.name]) for s in self.codec.message(name).signals
                     if s.name in _ALGORITHM_SIGNALS]  # (signal, the estimate it carries)
            return lambda est: self._algorithm_signals(est, pairs)
        if name.startswith("TiltDiag"):
            return self._diag_signals
        if name.startswith("TiltParams"):
            return self._params_signals
        raise FrameError(f"no content defined for output {name}")

    def _estimate_signals(self, est: Estimates) -> dict[str, object]:
        ok = self.status in (TILT_STATUS["OK"], TILT_STATUS["DEGRADED"])
        gyro_ok = "gyro" not in self._missing_now and self.inputs["gyro"].seen
        return {
            "TiltStatus": self.status,
            "TiltAngle": self._primary_now if ok else math.nan,  # this tick's, from _update_status
            "TiltRate": est.rate if gyro_ok else math.nan,
        }

    def _algorithm_signals(self, est: Estimates, pairs: list[tuple[str, str]]) -> dict[str, object]:
        return {signal: est.value(name) if self._available(name) else math.nan for signal, name in pairs}

    def _diag_signals(self, est: Estimates) -> dict[str, object]:
        c, missing = self.counters, self._missing_now
        asin, self._asin_latched = self._asin_latched, False
        pot = self.inputs["pot"]
        return {
            "DiagPendulumTimeout": int("pendulum" in missing),
            "DiagGyroTimeout": int("gyro" in missing),
            "DiagAccelTimeout": int("accel" in missing),
            "DiagAsinSaturated": int(asin),
            "DiagE2EErrors": saturate(c.e2e_errors, _BITS16),
            "DiagFramesLost": saturate(c.frames_lost, _BITS16),
            "DiagLoopOverrun": saturate(c.loop_overruns, _BITS16),
            "DiagPotTimeout": int(pot.seen and "pot" in missing),
            "DiagGyroBias": est.gyro_bias,
            "DiagTurnCompensation": self._turn_state,
            "DiagInvalidFrames": saturate(c.invalid_frames, _BITS16),
            "DiagBusErrors": saturate(c.bus_errors, _BITS8),
            "DiagTxDropped": saturate(c.tx_dropped, _BITS8),
            "DiagShedding": int(self.shedding),
            "DiagFramesShed": saturate(c.frames_shed, _BITS16),
            "DiagFramesInRate": self.live_load[0],
            "DiagCpuLoad": self.live_load[1],
            "DiagTickLateP99": self.live_load[2],
            "DiagSpeedTimeout": int(self.inputs["speed"].seen and "speed" in missing),
            "DiagYawTimeout": int(self.inputs["yaw"].seen and "yaw" in missing),
            "DiagInputChecksum": saturate(c.input_checksum, _BITS16),
            "DiagInputCounter": saturate(c.input_counter, _BITS16),
            "DiagInputQuality": saturate(c.input_quality, _BITS16),
        }

    @staticmethod
    def _params_signals(est: Estimates) -> dict[str, object]:
        return {
            "ParamK": est.k,
            "ParamL": est.l,
            "ParamM": est.m,
            "ParamN": est.n,
            "SupervisionCost": est.supervision_cost,
            "SupervisionUpdates": est.supervision_updates,
        }
