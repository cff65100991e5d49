"""A whole VW MQB car's traffic around tiltcan, for tests: every message of opendbc's
vw_mqb.dbc at a plausible cycle time, packed by opendbc's CANPacker (real counters and
checksums), with the simulated vehicle's speed and yaw rate (tiltcan.sim) in ESP_21 and
ESP_02 as the map config/vehicles/vw_mqb.toml reads them, merged with tiltcan's own
sensor frames (moved to that map's IDs).

    python -m tests.vehicle.cartraffic SCENARIO OUT.log [--seconds S] [--seed N] [--no-car]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from tiltcan.sim.logwriter import iter_frames, write_truth, truth_path

ROOT = Path(__file__).resolve().parents[2]
VW_MAP = ROOT / "config" / "vehicles" / "vw_mqb.toml"
VW_IDS = {"PendulumAngle": 0x140, "GyroRate": 0x141, "AccelXY": 0x142, "PotAngle": 0x143}
SPEED_YAW = ("VehicleSpeed", "YawRate")


def cycle_s(frame_id: int, extended: bool) -> float:
    """A plausible cycle time per ID band (VW's K-matrix puts fast chassis data low)."""
    if extended:
        return 1.0
    if frame_id < 0x100:
        return 0.010
    if frame_id < 0x200:
        return 0.020
    if frame_id < 0x400:
        return 0.100
    return 0.200


@dataclass
class Traffic:
    t: np.ndarray
    fid: np.ndarray
    ext: np.ndarray
    data: list[bytes]
    per_message: dict[str, int] = field(default_factory=dict)

    @property
    def rate(self) -> float:
        span = float(self.t[-1] - self.t[0]) if self.t.size > 1 else 1.0
        return self.t.size / span


def _variants(packer: object, name: str, address: int, values: dict[str, float], has_counter: bool) -> list[bytes]:
    """The frames of a message with constant values: one per counter value, by CANPacker."""
    if not has_counter:
        return [bytes(packer.pack(address, values))]  # type: ignore[attr-defined]
    return [bytes(packer.pack(address, {**values, "COUNTER": k})) for k in range(16)]  # type: ignore[attr-defined]


# Faults on ESP_02 (the yaw message), per frame in a time window: what a broken ESC sends
BAD_CHECKSUM, FROZEN_COUNTER, QUALITY_INVALID = "bad_checksum", "frozen_counter", "quality_invalid"


def _esp02(packer: object, k: int, r: float, fault: str | None, frozen: int) -> bytes:
    values = {"ESP_Gierrate": abs(r), "ESP_VZ_Gierrate": float(r < 0),
              "ESP_QBit_Gierrate": 1.0 if fault == QUALITY_INVALID else 0.0,
              "COUNTER": frozen if fault == FROZEN_COUNTER else k % 16}
    data = bytearray(packer.pack(0x101, values))  # type: ignore[attr-defined]
    if fault == BAD_CHECKSUM:
        data[0] ^= 0x5A  # the CRC byte: the payload stays plausible, only the checksum is wrong
    return bytes(data)


def car_traffic(seconds: float, seed: int, speed: tuple[np.ndarray, np.ndarray] | None = None,
                yaw: tuple[np.ndarray, np.ndarray] | None = None, scale: float = 1.0,
                yaw_faults: tuple[tuple[float, float, str], ...] = ()) -> Traffic:
    """Every vw_mqb.dbc message over ``seconds``; ESP_21/ESP_02 at the given (t, value) samples
    (speed m/s, yaw deg/s with the spec's sign) when given. ``scale`` multiplies every rate;
    ``yaw_faults``: (t0, t1, kind) windows in which ESP_02 is sent broken."""
    from opendbc.can import CANPacker
    from opendbc.can.dbc import DBC

    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xCA12]))
    packer = CANPacker("vw_mqb")
    dbc = DBC("vw_mqb")
    ts, fids, exts, datas = [], [], [], []
    per: dict[str, int] = {}
    for address, msg in sorted(dbc.msgs.items()):
        extended = address > 0x7FF
        has_counter = "COUNTER" in msg.sigs
        if msg.name == "ESP_21" and speed is not None:
            t = speed[0]
            frames = [bytes(packer.pack(address, {"ESP_v_Signal": v * 3.6, "COUNTER": k % 16}))
                      for k, v in enumerate(speed[1].tolist())]
        elif msg.name == "ESP_02" and yaw is not None:
            t = yaw[0]
            frames = []
            frozen = 0
            for k, (tk, r) in enumerate(zip(t.tolist(), yaw[1].tolist())):
                fault = next((kind for t0, t1, kind in yaw_faults if t0 <= tk < t1), None)
                if fault != FROZEN_COUNTER:
                    frozen = k % 16
                frames.append(_esp02(packer, k, r, fault, frozen))
        else:
            period = cycle_s(address, extended) / scale
            n = int(seconds / period)
            t = rng.uniform(0, period) + period * np.arange(n) + rng.normal(0, period * 0.01, n).clip(-period / 4, period / 4)
            variants = _variants(packer, msg.name, address, {}, has_counter)
            start = int(rng.integers(0, 16))
            frames = [variants[(start + k) % len(variants)] for k in range(n)]
        ts.append(np.asarray(t, dtype=np.float64))
        fids.append(np.full(len(frames), address, dtype=np.int64))
        exts.append(np.full(len(frames), extended))
        datas.extend(frames)
        per[msg.name] = len(frames)
    t = np.concatenate(ts)
    order = np.argsort(t, kind="stable")
    return Traffic(t[order], np.concatenate(fids)[order], np.concatenate(exts)[order],
                   [datas[i] for i in order.tolist()], per)


def vw_log(result: object, path: Path, car: bool = True, seed: int = 0, channel: str = "vcan0",
           truth: bool = True, yaw_faults: tuple[tuple[float, float, str], ...] = ()) -> Traffic | None:
    """Write ``result`` (a SimResult) as the VW map's log: tiltcan's sensor frames at the
    map's IDs, and with ``car`` the whole car (speed and yaw in ESP_21 / ESP_02). Without
    ``car``, only ESP_21 and ESP_02 (the inputs; no foreign frame)."""
    own = list(iter_frames(result, channel=channel, ids=VW_IDS, skip=SPEED_YAW))
    speed = (result.speed_t, result.speed_mps) if result.speed_t.size else None  # type: ignore[attr-defined]
    yaw = (result.yaw_t, result.yaw_dps) if result.yaw_t.size else None  # type: ignore[attr-defined]
    traffic = car_traffic(float(result.seconds), seed, speed, yaw, yaw_faults=yaw_faults)  # type: ignore[attr-defined]
    keep = np.ones(traffic.t.size, dtype=bool)
    if not car:
        keep = np.isin(traffic.fid, [0xFD, 0x101])
    vehicle = [can.Message(timestamp=float(traffic.t[i]), arbitration_id=int(traffic.fid[i]),
                           is_extended_id=bool(traffic.ext[i]), data=traffic.data[i], channel=channel, is_rx=True)
               for i in np.flatnonzero(keep).tolist()]
    merged = sorted(own + vehicle, key=lambda m: m.timestamp)
    with can.Logger(str(path)) as logger:
        for m in merged:
            logger.on_message_received(m)
    if truth:
        write_truth(result, truth_path(path))
    return traffic


def main(argv: list[str] | None = None) -> int:
    import argparse

    from tiltcan.sim import simulate

    p = argparse.ArgumentParser(prog="python -m tests.vehicle.cartraffic")
    p.add_argument("scenario")
    p.add_argument("out", type=Path)
    p.add_argument("--seconds", type=float)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-car", action="store_true")
    a = p.parse_args(argv)
    from tiltcan.sim.scenarios import get_scenario

    sc = get_scenario(a.scenario)
    result = simulate(a.scenario, a.seconds or sc.seconds, None, a.seed, None)
    traffic = vw_log(result, a.out, car=not a.no_car, seed=a.seed)
    print(f"{a.out}: car traffic {traffic.rate:.0f} frames/s over {len(traffic.per_message)} messages")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
