"""Host-side helpers: write candump -L logs with python-can + cantools + E2E, read recordings."""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from pathlib import Path

import can
import cantools
from e2e.p01 import E2E_P01_DATAID_BOTH, e2e_p01_check, e2e_p01_protect

REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "dbc" / "tiltcan.dbc"

INPUT_IDS = {"PendulumAngle": 0x100, "GyroRate": 0x101, "AccelXY": 0x102, "PotAngle": 0x103}


def database() -> cantools.database.can.Database:
    return cantools.database.load_file(str(DBC), strict=True)


def output_messages(db) -> list:
    return [m for m in db.messages if "TILTCAN" in m.senders]


@dataclass
class Frame:
    t: float
    channel: str
    can_id: int
    data: bytes


class Encoder:
    """Frames as a sensor node would send them: counter 0..14 per message, E2E P01 CRC."""

    def __init__(self, db) -> None:
        self.db = db
        self.counters: dict[str, int] = {}

    def encode(self, name: str, **signals: float) -> tuple[int, bytes]:
        msg = self.db.get_message_by_name(name)
        counter = self.counters.get(name, 0)
        self.counters[name] = (counter + 1) % 15
        values = {f"{name}Crc": 0, f"{name}Counter": counter, **signals}
        data = bytearray(msg.encode(values, strict=True))
        e2e_p01_protect(data, msg.frame_id, data_id_mode=E2E_P01_DATAID_BOTH, increment_counter=False)
        return msg.frame_id, bytes(data)


def write_log(path: Path, frames: list[Frame]) -> None:
    """A candump -L log (python-can's canutils writer), as canplayer -I reads it."""
    with can.CanutilsLogWriter(str(path), channel="vcan0") as writer:
        for f in frames:
            writer.on_message_received(can.Message(timestamp=f.t, arbitration_id=f.can_id,
                                                   data=f.data, is_extended_id=False,
                                                   channel=f.channel))


def read_log(path: Path) -> list[Frame]:
    out = []
    for msg in can.CanutilsLogReader(str(path)):
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        out.append(Frame(msg.timestamp, str(msg.channel), msg.arbitration_id, bytes(msg.data)))
    return out


def e2e_ok(can_id: int, data: bytes) -> bool:
    return len(data) == 8 and e2e_p01_check(bytearray(data), can_id, data_id_mode=E2E_P01_DATAID_BOTH)


def median_period(frames: list[Frame], can_id: int) -> float:
    ts = [f.t for f in frames if f.can_id == can_id]
    if len(ts) < 3:
        raise AssertionError(f"only {len(ts)} frames of 0x{can_id:X}")
    return statistics.median(b - a for a, b in zip(ts, ts[1:]))


def nominal_sensors(db, seconds: float, tilt_deg: float = 5.0, t0: float = 0.0,
                    silent: dict[str, tuple[float, float]] | None = None,
                    rates: dict[str, float] | None = None) -> list[Frame]:
    """Static-tilt sensor frames at fixed rates; a sensor in ``silent`` stops for (start, end)."""
    import math

    rates = rates or {"PendulumAngle": 250.0, "GyroRate": 250.0, "AccelXY": 250.0}
    silent = silent or {}
    enc = Encoder(db)
    g = 9.80665
    values = {
        "PendulumAngle": {"PendulumAngle": tilt_deg},
        "GyroRate": {"GyroRate": 0.0},
        "AccelXY": {"AccelX": g * math.sin(math.radians(tilt_deg)),
                    "AccelY": g * math.cos(math.radians(tilt_deg))},
        "PotAngle": {"PotAngle": tilt_deg},
    }
    frames = []
    for name, rate in rates.items():
        n = int(seconds * rate)
        for i in range(n):
            t = i / rate
            gap = silent.get(name)
            if gap and gap[0] <= t < gap[1]:
                continue
            can_id, data = enc.encode(name, **values[name])
            # a few hundred microseconds apart per sensor so frames interleave
            frames.append(Frame(t0 + t + 0.0003 * list(rates).index(name), "vcan0", can_id, data))
    frames.sort(key=lambda f: f.t)
    return frames


def thin_log(src: Path, dst: Path, keep_every: dict[int, int]) -> int:
    """Keep every n-th frame of each ID (re-counted, re-protected) so a live replay stays within
    what the UML guest receives without loss; returns frames per second of the result."""
    db = database()
    enc = Encoder(db)
    seen: dict[int, int] = {}
    out = []
    for f in read_log(src):
        n = seen.get(f.can_id, 0)
        seen[f.can_id] = n + 1
        step = keep_every.get(f.can_id, 1)
        if n % step:
            continue
        msg = db.get_message_by_frame_id(f.can_id)
        sig = msg.decode(f.data, decode_choices=False, scaling=True)
        payload = {k: v for k, v in sig.items() if not k.endswith(("Crc", "Counter"))}
        _, data = enc.encode(msg.name, **payload)
        out.append(Frame(f.t, f.channel, f.can_id, data))
    write_log(dst, out)
    span = out[-1].t - out[0].t
    return int(len(out) / span) if span > 0 else len(out)


def decode_blocks(text: str) -> list[tuple[str, dict[str, str]]]:
    """Parse `python -m cantools decode --single-line` output: (message, {signal: 'value unit'})."""
    out = []
    for line in text.splitlines():
        if " :: " not in line:
            continue
        body = line.split(" :: ", 1)[1]
        if "(" not in body:
            continue
        name, rest = body.split("(", 1)
        sig = {}
        for part in rest.rstrip(")").split(", "):
            if ": " in part:
                k, v = part.split(": ", 1)
                sig[k.strip()] = v.strip()
        out.append((name.strip(), sig))
    return out
