"""Helpers: synthetic sensor streams encoded as a sensor node would send them."""

from __future__ import annotations

import math
from pathlib import Path

import can
import pytest

from tiltcan.wire import Codec

DBC = Path(__file__).resolve().parents[2] / "dbc" / "tiltcan.dbc"


class Sensors:
    """Frames of a rig held at a constant tilt: pendulum, gyro and accel at their rates."""

    def __init__(self, tilt_deg: float = 5.0, bias_dps: float = 0.5) -> None:
        self.codec = Codec(DBC)
        self.tilt = tilt_deg
        self.bias = bias_dps

    def frame(self, kind: str, t: float) -> can.Message:
        g = 9.80665
        th = math.radians(self.tilt)
        name, signals = {
            "pendulum": ("PendulumAngle", {"PendulumAngle": self.tilt}),
            "gyro": ("GyroRate", {"GyroRate": self.bias}),
            "accel": ("AccelXY", {"AccelX": g * math.sin(th), "AccelY": g * math.cos(th)}),
            "pot": ("PotAngle", {"PotAngle": self.tilt}),
        }[kind]
        return self.codec.encode(name, signals, timestamp=t)

    def stream(self, t0: float, t1: float, rates: dict[str, float]) -> list[can.Message]:
        frames = []
        for kind, hz in rates.items():
            n = int(round((t1 - t0) * hz))
            frames += [self.frame(kind, t0 + i / hz) for i in range(n)]
        frames.sort(key=lambda m: m.timestamp)
        return frames


@pytest.fixture
def sensors() -> Sensors:
    return Sensors()
