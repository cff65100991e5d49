"""The one pipeline: frames in, output frames out. No sockets, no files, no clocks.

    frames -> decode + E2E check -> input store (deadlines) -> estimators
           -> encode + E2E -> frames

``tiltcan process`` drives it with a log's timestamps, ``tiltcan run`` with a
fixed-rate scheduler, ``tiltcan demo`` with a simulation; all three share this class.
"""

from __future__ import annotations

import math
import re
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

if TYPE_CHECKING:
    from tiltcan.config import Settings

_BITS16 = 16
_BITS8 = 8
_isfinite = math.isfinite
_VALUE = re.compile(r"=\S+ ")  # "PotAngle=-1493.72 outside [-180, 180]" -> "PotAngle outside [-180, 180]"


class Pipeline:
    """Timestamped frames in; timestamped, protected output frames out."""

    def __init__(
        self, settings: Settings, codec: Codec | None = None, supervision: _supervision.SupervisionIO | None = None
    ) -> None:
        self.codec = codec if codec is not None else Codec()
        self._decode = self.codec.decode
        self.settings = settings
        self.counters = Counters()
        self.reasons: dict[str, int] = {}  # why frames were rejected, for reports
        self.inputs = InputStore(settings.inputs)
        self.bank = EstimatorBank(settings.estimation)
        self._supervision_io = supervision
        self.supervisor = _supervision.build(settings, self.bank, supervision)  # None unless enabled
        self._input_of_id = {
            self.codec.message(msg).frame_id: name for name, msg in INPUT_MESSAGE.items()
        }
        self.input_ids = frozenset(self._input_of_id)
        sinks = {"pendulum": self._to_pendulum, "gyro": self._to_gyro, "accel": self._to_accel, "pot": self._to_pot,
                 "speed": self._to_speed, "yaw": self._to_yaw}
        # Per input ID: (input name, its state, where its values go), one lookup per frame.
        self._routes = {fid: (n, self.inputs[n], sinks[n]) for fid, n in self._input_of_id.items()}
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

    # -- configuration -----------------------------------------------------------

    def _periods(self, settings: Settings) -> dict[str, float]:
        return output_periods(self.codec.db.messages, settings.outputs)

    def _roles(self, settings: Settings) -> tuple[frozenset[str], frozenset[str]]:
        """Inputs the primary needs and the optional ones; caches each estimator's inputs."""
        self._requires = {name: requires(name, settings.estimation) for name in _ALGORITHM_SIGNALS.values()}
        needed = requires(settings.estimation.primary, settings.estimation)
        return needed, _USED_INPUTS - needed

    def reload(self, settings: Settings) -> None:
        """New settings without losing the schedule, the counters or filter state."""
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
            counters.ignored_frames += 1
            return
        name, state, sink = route
        t = msg.timestamp
        if not _isfinite(t):
            self._reject("invalid_frames", f"{name}: timestamp not finite")
            return
        if self.schedule.started is None:
            self.schedule.start(t)
        e2e_on = state.settings.e2e
        try:
            decoded = self._decode(msg, True, e2e_on)  # shape, then E2E, then values
        except FrameError as exc:
            # the kind of fault, not its value: a garbage flood must not grow ``reasons`` without bound
            self._reject("invalid_frames", f"{name}: {_VALUE.sub(' ', exc.reason.split(':')[0])}")
            return
        if e2e_on:
            if decoded.crc_ok is False:
                self._reject("e2e_errors", f"{name}: bad CRC")
                return
            if decoded.counter is not None:
                period = state.period  # nan until known: then no elapsed-time estimate
                elapsed = (t - state.last_time) / period if period > 0.0 else None
                result = state.counter.update(decoded.counter, elapsed)
                if result.verdict is CounterVerdict.REPEATED or result.verdict is CounterVerdict.INVALID:
                    self._reject("e2e_errors", f"{name}: counter {result.verdict.value}")
                    return
                counters.frames_lost += result.lost
        # after the counter: a frame received with a bad timestamp was not lost
        if state.frames and t < state.last_time:
            self._reject("invalid_frames", f"{name}: timestamp went back")
            return
        state.accept(t)
        counters.inputs_used += 1
        sink(t, decoded.values)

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
        return self.schedule.next_due()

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
        if not due:
            return iter(())
        est = self.bank.estimates()
        self._update_status(max(t for t, _ in due), est)
        if self.bank.take_asin_saturated():
            self._asin_latched = True
        return self._encode_due(due, est, now)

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
