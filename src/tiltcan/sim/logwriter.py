"""Turn a :class:`SimResult` into CAN frames and a log file, plus the truth sidecar.

Frames are encoded with :class:`tiltcan.wire.codec.Codec` (E2E Profile 1
included). The alive counter is the sender's frame number modulo 15, so frames
lost on the bus show up as counter gaps. Frame faults (``SimResult.faults``)
are applied to the encoded bytes afterwards. Any python-can log format is
chosen by the output's extension (``.log`` candump -L, ``.asc``, ``.blf``,
``.csv``, ``.trc``, ...), frames sorted by timestamp. The truth goes to
``OUT.truth.npz`` next to the log (see :func:`truth_path`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import can
import numpy as np

from tiltcan.errors import LogFormatError, SimulationError
from tiltcan.offline.wirevec import crc8
from tiltcan.sim.simulator import SimResult

if TYPE_CHECKING:
    from tiltcan.wire.codec import Codec

DEFAULT_CHANNEL = "vcan0"
_COUNTER_MODULO = 15


@dataclass
class LogSummary:
    """What was written."""

    path: Path
    truth: Path | None
    frames: dict[str, int] = field(default_factory=dict)
    corrupted: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(self.frames.values())


def truth_path(log_path: str | Path) -> Path:
    """The sidecar for ``log_path``: the same name plus ``.truth.npz`` (``sim.log.truth.npz``)."""
    log_path = Path(log_path)
    return log_path.with_name(log_path.name + ".truth.npz")


def _streams(result: SimResult) -> list[tuple[str, np.ndarray, np.ndarray, dict[str, np.ndarray]]]:
    streams = [
        ("PendulumAngle", result.pendulum_t, result.pendulum_seq, {"PendulumAngle": result.pendulum_deg}),
        ("GyroRate", result.gyro_t, result.gyro_seq, {"GyroRate": result.gyro_dps}),
        ("AccelXY", result.accel_t, result.accel_seq, {"AccelX": result.accel_x, "AccelY": result.accel_y}),
        ("PotAngle", result.pot_t, result.pot_seq, {"PotAngle": result.pot_deg}),
        ("VehicleSpeed", result.speed_t, result.speed_seq, {"VehicleSpeed": result.speed_mps}),
        ("YawRate", result.yaw_t, result.yaw_seq, {"YawRate": result.yaw_dps}),
    ]
    return [s for s in streams if s[1].size]


def pack_payloads(codec: Codec, name: str, signals: dict[str, np.ndarray], counters: np.ndarray) -> np.ndarray:
    """Payloads (n x DLC uint8) of message ``name``, counter set, CRC byte still 0.

    Vectorised equivalent of ``Codec.encode`` for little-endian signals: physical
    values clamped to the DBC range, raw = round((v - offset) / scale), placed at
    the signal's bits. :func:`iter_frames` checks it against ``Codec.encode``.
    """
    message = codec.message(name)
    counter_name = f"{name}Counter"
    words = np.zeros(counters.size, dtype=np.uint64)
    for sig in message.signals:
        if sig.byte_order != "little_endian" or message.length > 8:
            raise SimulationError(f"{name}.{sig.name}: only little-endian classic frames can be packed")
        if sig.name == counter_name:
            raw = counters.astype(np.int64)
        elif sig.name in signals:
            value = np.asarray(signals[sig.name], dtype=float)
            lo = -np.inf if sig.minimum is None else float(sig.minimum)
            hi = np.inf if sig.maximum is None else float(sig.maximum)
            raw = np.round((np.clip(value, lo, hi) - float(sig.offset)) / float(sig.scale)).astype(np.int64)
        else:
            continue  # the CRC (filled by protect) or a signal the simulator does not send: 0
        mask = (1 << sig.length) - 1
        words |= (raw.astype(np.uint64) & np.uint64(mask)) << np.uint64(sig.start)
    return words.astype("<u8").view(np.uint8).reshape(-1, 8)[:, : message.length].copy()


def protect_payloads(can_id: int, payloads: np.ndarray) -> None:
    """E2E Profile 1 CRC (CRC-8 SAE J1850 over ID low, ID high, bytes 1..7) into byte 0, vectorised.

    Same result as ``tiltcan.wire.e2e.protect`` frame by frame (checked in iter_frames and the tests).
    """
    payloads[:, 0] = crc8(can_id, payloads)


def _check_against_codec(codec: Codec, name: str, packed: bytes, signals: dict[str, float], counter: int) -> None:
    from tiltcan.wire import e2e

    payload = bytearray(packed)
    e2e.protect(codec.message(name).frame_id, payload)
    reference = bytes(codec.encode(name, signals, timestamp=0.0, counter=counter).data)
    if reference != bytes(payload):
        raise SimulationError(
            f"internal: packed {name} {payload.hex()} differs from Codec.encode {reference.hex()}"
        )


def iter_frames(
    result: SimResult,
    channel: str = DEFAULT_CHANNEL,
    dbc: str | Path | None = None,
    summary: LogSummary | None = None,
    progress: Callable[[float], None] | None = None,
    ids: dict[str, int] | None = None,
    skip: tuple[str, ...] = (),
) -> Iterator[can.Message]:
    """Every input frame of ``result``, protected, faults applied, in timestamp order.

    ``ids``: tiltcan's IDs moved (``[ids]``); ``skip``: messages not written (e.g. the
    vehicle's speed and yaw rate, sent in the vehicle's own messages instead)."""
    from tiltcan.wire import e2e
    from tiltcan.wire.codec import Codec

    codec = Codec(dbc, ids=ids)
    streams = [s for s in _streams(result) if s[0] not in skip]
    faults = result.faults
    rng = np.random.default_rng(np.random.SeedSequence([result.seed, 0xFA17]))
    # counters, with persistent skips where a counter-jump fault strikes
    rolls, payloads, ids = [], [], []
    for name, _, seq, signals in streams:
        roll = rng.random(seq.size) if faults.any else np.ones(seq.size)
        jumps = np.where(
            (roll >= faults.bad_crc_prob) & (roll < faults.bad_crc_prob + faults.counter_jump_prob),
            rng.integers(2, 8, seq.size), 0,
        )
        counters = (seq + np.cumsum(jumps)) % _COUNTER_MODULO
        packed = pack_payloads(codec, name, signals, counters)
        for i in range(min(3, seq.size)):  # guard: identical to the lead's encoder
            _check_against_codec(codec, name, bytes(packed[i]),
                                 {k: float(v[i]) for k, v in signals.items()}, int(counters[i]))
        frame_id = codec.message(name).frame_id
        protect_payloads(frame_id, packed)
        for i in range(min(3, seq.size)):
            if not e2e.crc_ok(frame_id, bytes(packed[i])):
                raise SimulationError(f"internal: vectorised CRC of {name} disagrees with e2e.protect")
        rolls.append(roll)
        payloads.append(packed)
        ids.append(codec.message(name).frame_id)
    times = np.concatenate([s[1] for s in streams])
    which = np.concatenate([np.full(s[1].size, i) for i, s in enumerate(streams)])
    index = np.concatenate([np.arange(s[1].size) for s in streams])
    order = np.argsort(times, kind="stable")
    p_crc = faults.bad_crc_prob
    p_jump = p_crc + faults.counter_jump_prob
    p_garbage = p_jump + faults.garbage_prob
    if summary is not None:
        summary.frames.update({name: int(t.size) for name, t, _, _ in streams})
    rows = [p.tolist() for p in payloads]
    roll_lists = [r.tolist() for r in rolls]
    stamps = times.tolist()
    n = order.size
    message_cls = can.Message
    for k, (pos, s, i) in enumerate(zip(order.tolist(), which[order].tolist(), index[order].tolist(), strict=True)):
        data = bytearray(rows[s][i])
        roll = roll_lists[s][i]
        fault = None
        if roll < p_garbage:
            fault = "bad_crc" if roll < p_crc else "counter_jump" if roll < p_jump else "garbage"
            if fault == "bad_crc":
                data[int(rng.integers(2, len(data)))] ^= 1 << int(rng.integers(0, 8))
            elif fault == "garbage":
                length = len(data) if rng.random() < 0.7 else int(rng.integers(0, len(data)))
                data = bytearray(rng.integers(0, 256, length, dtype=np.uint8).tobytes())
        msg = message_cls(timestamp=stamps[pos], arbitration_id=ids[s], is_extended_id=False,
                          dlc=len(data), data=data, channel=channel, is_rx=True)
        if fault and summary is not None:
            summary.corrupted[fault] = summary.corrupted.get(fault, 0) + 1
        if progress is not None and k % 20000 == 0:
            progress(k / n)
        yield msg
    if progress is not None:
        progress(1.0)


def write_truth(result: SimResult, path: str | Path) -> Path:
    """Write the truth sidecar (``numpy.savez``, load with ``numpy.load``); returns its path.

    Arrays: ``t`` (s), ``theta_deg``, ``theta_dot_dps``, ``theta_ddot_dps2``,
    ``phi_deg`` (true pendulum angle relative to the body), ``psi_deg``,
    ``pivot_ax``, ``pivot_ay`` (m/s^2); on a vehicle also ``speed_mps``, ``yaw_rate_dps``
    (the path's turn rate about the world vertical) and ``apparent_vertical_deg`` (the
    direction of the specific force at P2: what the pendulum hangs along); ``theta_deg`` is
    always the true lean against gravity; scalars ``rig_<field>`` (SI),
    ``normalised_damping`` (s), ``normalised_inertia`` (s^2), ``seed``,
    ``seconds``; strings ``scenario``, ``vibration``, ``rig_json``,
    ``sensors_json``, ``faults_json``.
    """
    path = Path(path)
    norm = result.rig.normalised()
    arrays: dict[str, object] = {
        "t": result.t,
        "theta_deg": result.theta_deg,
        "theta_dot_dps": result.theta_dot_dps,
        "theta_ddot_dps2": result.theta_ddot,
        "phi_deg": result.phi_deg,
        "psi_deg": result.psi_deg,
        "pivot_ax": result.pivot_ax,
        "pivot_ay": result.pivot_ay,
        **({"speed_mps": result.true_speed_mps, "yaw_rate_dps": result.true_yaw_rate_dps,
            "apparent_vertical_deg": result.apparent_vertical_deg} if result.true_speed_mps.size else {}),
        "normalised_damping": np.float64(norm["damping"]),
        "normalised_inertia": np.float64(norm["inertia"]),
        "seed": np.int64(result.seed),
        "seconds": np.float64(result.seconds),
        "scenario": np.str_(result.scenario),
        "vibration": np.str_(result.vibration),
        "rig_json": np.str_(json.dumps(result.rig.to_dict())),
        "sensors_json": np.str_(json.dumps(result.sensors)),
        "faults_json": np.str_(json.dumps(asdict(result.faults))),
    }
    arrays.update({f"rig_{k}": np.float64(v) for k, v in result.rig.to_dict().items()})
    try:
        with path.open("wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
    except OSError as exc:
        raise SimulationError(f"cannot write truth file {str(path)!r}: {exc.strerror or exc}") from exc
    return path


def write_log(
    result: SimResult,
    path: str | Path,
    channel: str = DEFAULT_CHANNEL,
    dbc: str | Path | None = None,
    truth: bool = True,
    progress: Callable[[float], None] | None = None,
) -> LogSummary:
    """Write ``result``'s frames to ``path`` (format by extension) and, if ``truth``, the sidecar."""
    path = Path(path)
    if path.is_dir():
        raise SimulationError(f"output {str(path)!r} is a directory")
    if not path.parent.is_dir():
        raise SimulationError(f"output directory {str(path.parent)!r} does not exist")
    summary = LogSummary(path=path, truth=None)
    try:
        logger = can.Logger(str(path))
    except ValueError as exc:  # unknown extension
        raise LogFormatError(f"output {str(path)!r}: {exc}") from exc
    except ImportError as exc:  # e.g. .mf4 without asammdf
        raise LogFormatError(f"output {str(path)!r}: format needs a missing package: {exc}") from exc
    except OSError as exc:
        raise SimulationError(f"cannot write output {str(path)!r}: {exc.strerror or exc}") from exc
    try:
        with logger:
            for msg in iter_frames(result, channel=channel, dbc=dbc, summary=summary, progress=progress):
                logger.on_message_received(msg)
    except OSError as exc:
        raise SimulationError(f"cannot write output {str(path)!r}: {exc.strerror or exc}") from exc
    if truth:
        summary.truth = write_truth(result, truth_path(path))
    return summary
