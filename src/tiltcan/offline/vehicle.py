"""The batch engine's input stage for roles read from vehicle messages (the input map).

The frames of a mapped vehicle message are selected over arrays (by ID, or by PGN and
source address for J1939); each then goes through the same
:class:`~tiltcan.vehicle.decode.VehicleRole` and :class:`InputState` the streaming pipeline
uses, in order: vehicle messages come at 10-100 Hz, a few thousand frames in a long log.
So ``process`` gives the same bytes with either engine, foreign frames skipped by one mask.
"""

from __future__ import annotations

import numpy as np

from tiltcan.offline.frames import FrameArrays
from tiltcan.pipeline.inputs import InputState
from tiltcan.vehicle.decode import TOTAL, Rejected, VehicleRole
from tiltcan.vehicle.inputmap import CAN_EFF_MASK, InputMap


def _pgn(fid: np.ndarray) -> np.ndarray:
    pgn = (fid >> 8) & 0x3FFFF
    return np.where(((pgn >> 8) & 0xFF) < 240, pgn & 0x3FF00, pgn)


def vehicle_frames(fa: FrameArrays, imap: InputMap) -> dict[str, np.ndarray]:
    """Per mapped role, which frames carry its message (bool per frame)."""
    out = {}
    data_frames = ~fa.err
    for name, role in imap.vehicle.items():
        if role.pgn is not None:
            sel = data_frames & fa.ext & (_pgn(fa.fid & CAN_EFF_MASK) == role.pgn)
            if role.source_address is not None:
                sel &= (fa.fid & 0xFF) == role.source_address
        else:
            sel = data_frames & (fa.ext == role.extended) & (fa.fid == role.frame_id)
        out[name] = sel
    return out


def vehicle_input(fa: FrameArrays, sel: np.ndarray, role: VehicleRole, state: InputState,
                  ev: dict[str, np.ndarray], reasons: dict[str, int]) -> "InputStream":
    from tiltcan.offline.inputs import InputStream

    name = role.role
    index, times, periods = [], [], []
    values: dict[str, list[float]] = {v.target: [] for v in role.values}
    for i in np.flatnonzero(sel).tolist():
        t = float(fa.t[i])
        if not np.isfinite(t):
            _count(ev, reasons, "invalid_frames", i, f"{name}: timestamp not finite")
            continue
        if fa.rtr[i]:
            _count(ev, reasons, "invalid_frames", i, f"{name}: remote frame")
            continue
        nb = int(fa.nbytes[i])
        try:
            got, lost = role.decode_data(bytes(fa.data[i, :nb]) if nb <= 8 else bytes(nb), t, state.period)
        except Rejected as exc:
            ev[exc.counter][i] += 1
            total = TOTAL[exc.counter]
            if total is not None and total != exc.counter:
                ev[total][i] += 1
            reasons[exc.reason] = reasons.get(exc.reason, 0) + 1
            continue
        if lost:
            ev["frames_lost"][i] += lost
        if state.frames and t < state.last_time:
            _count(ev, reasons, "invalid_frames", i, f"{name}: timestamp went back")
            continue
        state.accept(t)
        ev["inputs_used"][i] = 1
        index.append(i)
        times.append(t)
        periods.append(state.period)
        for k, v in got.items():
            values[k].append(v)
    return InputStream(name, np.asarray(index, dtype=np.int64), np.asarray(times, dtype=np.float64),
                       np.asarray(periods, dtype=np.float64),
                       {k: np.asarray(v, dtype=np.float64) for k, v in values.items()})


def _count(ev: dict[str, np.ndarray], reasons: dict[str, int], counter: str, i: int, reason: str) -> None:
    ev[counter][i] += 1
    reasons[reason] = reasons.get(reason, 0) + 1
