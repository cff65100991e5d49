"""tiltcan as a J1939 slope sensor: address claim, SSI2 (and ARI), DM1, Requests.

Without I/O: :meth:`J1939Node.on_frame` takes received frames, :meth:`J1939Node.poll`
the tick's :class:`~tiltcan.profiles.view.TiltView`; both return frames to send,
each with its send time. Nothing but address claims goes out before the address is
claimed or after it is lost.
"""

from __future__ import annotations

import math

import can

from tiltcan.profiles.j1939 import pgns
from tiltcan.profiles.j1939.claim import AddressClaimer, Frame, State
from tiltcan.profiles.j1939.ids import (GLOBAL, PGN_ACK, PGN_ADDRESS_CLAIMED, PGN_ARI, PGN_DM1, PGN_REQUEST,
                                        PGN_SSI2, PGN_TP_CM, PGN_TP_DT, Name, can_id, parse_id)
from tiltcan.profiles.settings import J1939Settings
from tiltcan.profiles.view import INVALID, OK, TiltView, next_on_grid

PRIORITY_SSI2 = 3
PRIORITY_ARI = 3
PRIORITY_DM1 = 6
PRIORITY_ACK = 6
PRIORITY_TP = 7

# DM1's DTCs: a missing input is a manufacturer-specific SPN (520192 + n) with FMI 9
# (abnormal update rate); an invalid angle with no input missing is the angle's SPN, FMI 2.
SPN_INPUT = {"pendulum": 520192, "gyro": 520193, "accel": 520194, "speed": 520195, "yaw": 520196}
FMI_UPDATE_RATE = 9
FMI_ERRATIC = 2
SPN_ANGLE = {"pitch": 3318, "roll": 3319}

# receive filters: Requests and Address Claimed, from anyone to anyone (kernel filters on PF)
FILTERS = [{"can_id": PGN_REQUEST << 8, "can_mask": 0x3FF0000, "extended": True},
           {"can_id": PGN_ADDRESS_CLAIMED << 8, "can_mask": 0x3FF0000, "extended": True}]


def name_of(s: J1939Settings) -> Name:
    return Name(s.identity_number, s.manufacturer_code, s.ecu_instance, s.function_instance, s.function,
                s.vehicle_system, s.vehicle_system_instance, s.industry_group, s.arbitrary_address_capable)


class J1939Node:
    def __init__(self, settings: J1939Settings, axis: str) -> None:
        self.settings = settings
        self.axis = axis
        self.claimer = AddressClaimer(name_of(settings), settings.preferred_address, settings.on_lost,
                                      settings.address_min, settings.address_max)
        self._started = False
        self._anchor = 0.0  # the first tick: the cycles' grid
        self._next_ssi2 = -math.inf
        self._next_dm1 = -math.inf
        self._last: TiltView | None = None
        self._dtc_active: dict[tuple[int, int], int] = {}  # (SPN, FMI) -> occurrences
        self._occurrences: dict[tuple[int, int], int] = {}
        self._bam: list[Frame] = []  # DT packets queued at their send times
        self.suppressed = 0  # frames not sent because the address was not (or no longer) ours
        self.answered: dict[str, int] = {"request": 0, "nack": 0, "ignored": 0}

    @property
    def address(self) -> int | None:
        return self.claimer.address if self.claimer.state is not State.LOST else None

    # -- received frames ----------------------------------------------------------
    def wants(self, msg: can.Message) -> bool:
        if not msg.is_extended_id:
            return False
        pf = (msg.arbitration_id >> 16) & 0xFF
        return pf in (0xEA, 0xEE)

    def on_frame(self, msg: can.Message) -> list[Frame]:
        p = parse_id(msg.arbitration_id)
        t = msg.timestamp
        if p.pgn == PGN_ADDRESS_CLAIMED:
            return self.claimer.on_claim(t, p.source, bytes(msg.data))
        if p.pgn != PGN_REQUEST:
            return []
        if len(msg.data) < 3:
            self.answered["ignored"] += 1  # J1939-21: a Request carries the 3-byte PGN
            return []
        requested = int.from_bytes(bytes(msg.data[:3]), "little")
        if requested == PGN_ADDRESS_CLAIMED:
            return self.claimer.on_request(t, p.dest)
        me = self.address
        if me is None or p.dest not in (GLOBAL, me) or not self.claimer.may_send(t):
            return []
        if self._last is not None:
            if requested == PGN_SSI2:
                self.answered["request"] += 1
                return [self._ssi2(t, self._last)]
            if requested == PGN_ARI and self.settings.ari:
                self.answered["request"] += 1
                return [self._ari(t, self._last)]
            if requested == PGN_DM1:
                self.answered["request"] += 1
                return self._dm1(t)
        if p.dest == GLOBAL:
            self.answered["ignored"] += 1  # J1939-21: no NACK to a global request
            return []
        self.answered["nack"] += 1
        return [Frame(t, can_id(PRIORITY_ACK, PGN_ACK, me, GLOBAL), pgns.nack(requested, p.source))]

    def next_due(self) -> float:
        if not self._started:
            return math.inf  # the first tiltcan tick starts the node
        return min(self._next_ssi2, self._next_dm1)  # BAM packets ride on these ticks (50 ms: on the grid)

    # -- the tick -------------------------------------------------------------------
    def poll(self, view: TiltView) -> list[Frame]:
        t = view.t
        self._last = view
        out: list[Frame] = []
        if not self._started:
            self._started = True
            self._anchor = t
            out += self.claimer.start(t)
        self._update_dtcs(view)
        may = self.claimer.may_send(t)
        bam = self._due_bam(t)
        out += bam if may else []
        if t >= self._next_ssi2 - 1e-6:  # the schedules run on while silent: nothing is sent late in a burst
            self._next_ssi2 = next_on_grid(self._anchor, self.settings.ssi2_cycle_ms / 1000.0, t)
            if may:
                out.append(self._ssi2(t, view))
                if self.settings.ari:
                    out.append(self._ari(t, view))
            else:
                self.suppressed += 1
        if t >= self._next_dm1 - 1e-6:
            self._next_dm1 = next_on_grid(self._anchor, self.settings.dm1_cycle_ms / 1000.0, t)
            if may:
                out += self._dm1(t)
        return out

    def _due_bam(self, t: float) -> list[Frame]:
        due = [f for f in self._bam if f.t <= t + 1e-6]
        self._bam = [f for f in self._bam if f.t > t + 1e-6]
        return [Frame(t, f.arbitration_id, f.data) for f in due]

    def _fom(self, view: TiltView) -> int:
        if not view.valid:
            return pgns.FOM_NA
        return pgns.FOM_OK if view.status == OK else pgns.FOM_DEGRADED

    def _ssi2(self, t: float, view: TiltView) -> Frame:
        fom = self._fom(view)
        angle = view.angle if view.valid else math.nan
        pitch, roll = (angle, math.nan) if self.axis == "pitch" else (math.nan, angle)
        fp, fr = (fom, pgns.FOM_NA) if self.axis == "pitch" else (pgns.FOM_NA, fom)
        data = pgns.ssi2(pitch, roll, fp, fr, view.latency_s)
        return Frame(t, can_id(PRIORITY_SSI2, PGN_SSI2, self.claimer.address), data)

    def _ari(self, t: float, view: TiltView) -> Frame:
        fom = pgns.FOM_NA if not math.isfinite(view.rate) else (pgns.FOM_OK if view.status == OK else pgns.FOM_DEGRADED)
        rate = view.rate
        pr, rr = (rate, math.nan) if self.axis == "pitch" else (math.nan, rate)
        fp, fr = (fom, pgns.FOM_NA) if self.axis == "pitch" else (pgns.FOM_NA, fom)
        return Frame(t, can_id(PRIORITY_ARI, PGN_ARI, self.claimer.address), pgns.ari(pr, rr, fp, fr, view.latency_s))

    # -- DM1 --------------------------------------------------------------------------
    def _update_dtcs(self, view: TiltView) -> None:
        active = {(SPN_INPUT[n], FMI_UPDATE_RATE) for n in view.missing if n in SPN_INPUT}
        if view.status == INVALID and not active:
            active.add((SPN_ANGLE[self.axis], FMI_ERRATIC))
        new = active - set(self._dtc_active)
        for key in new:
            self._occurrences[key] = self._occurrences.get(key, 0) + 1
        self._dtc_active = {k: self._occurrences[k] for k in sorted(active)}
        if new:
            self._next_dm1 = min(self._next_dm1, view.t)  # a new fault goes out at once

    def active_dtcs(self) -> list[tuple[int, int, int]]:
        """(SPN, FMI, occurrences) of the active faults."""
        return [(spn, fmi, oc) for (spn, fmi), oc in self._dtc_active.items()]

    def _dm1(self, t: float) -> list[Frame]:
        src = self.claimer.address
        payload = pgns.dm1([pgns.dtc(spn, fmi, oc) for spn, fmi, oc in self.active_dtcs()])
        if len(payload) <= 8:
            return [Frame(t, can_id(PRIORITY_DM1, PGN_DM1, src), payload)]
        cm, dts = pgns.bam(PGN_DM1, payload)
        self._bam = [Frame(t + pgns.BAM_GAP_S * (i + 1), can_id(PRIORITY_TP, PGN_TP_DT, src, GLOBAL), d)
                     for i, d in enumerate(dts)]
        return [Frame(t, can_id(PRIORITY_TP, PGN_TP_CM, src, GLOBAL), cm)]
