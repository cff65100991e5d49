"""The scenario library: named motions with their vibration, duration and sensor setup."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

from tiltcan.errors import SimulationError
from tiltcan.sim.motions import Chirp, Motion, Sigmoid, Sine, Static, Steps, rider_lean
from tiltcan.sim.sensors import EncoderSpec, FrameFaults, GyroSpec, SensorSuite, Timing

MotionFactory = Callable[[float, int], Motion]  # (seconds, seed) -> motion


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    motion: MotionFactory
    vibration: str = "none"
    seconds: float = 10.0
    sensors: SensorSuite = field(default_factory=SensorSuite)
    faults: FrameFaults = field(default_factory=FrameFaults)


def _faulty_sensors() -> SensorSuite:
    base = SensorSuite()
    lossy = 0.02
    return replace(
        base,
        pendulum=replace(
            base.pendulum, timing=replace(base.pendulum.timing, loss_prob=lossy, dropouts=((20.0, 21.5),))
        ),
        gyro=replace(base.gyro, timing=replace(base.gyro.timing, loss_prob=lossy, dropouts=((10.0, 12.0),))),
        accel=replace(base.accel, timing=replace(base.accel.timing, loss_prob=lossy, dropouts=((10.0, 12.0),))),
        pot=None,
    )


def _benchmark_sensors() -> SensorSuite:
    """Every input at 1 kHz (the speed benchmark's "1 kHz output")."""
    base = SensorSuite()
    return replace(
        base,
        pendulum=EncoderSpec(timing=Timing(rate_hz=1000.0, clock_ppm=40.0)),
        gyro=GyroSpec(timing=Timing(rate_hz=1000.0, clock_ppm=-25.0)),
        pot=replace(base.pot, timing=Timing(rate_hz=1000.0, clock_ppm=15.0)) if base.pot else None,
    )


_SIGMOID = Sigmoid(start_deg=0.0, end_deg=20.0, t0=2.0, width=0.15)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("static", "static hold at 15 deg; the pendulum starts hanging world-down then settles",
                 lambda sec, seed: Static(15.0), "none", 10.0),
        Scenario("sigmoid", "Fig. 5-like sigmoid step 0 -> 20 deg at t = 2 s (10-90 % in 0.66 s), no vibration",
                 lambda sec, seed: _SIGMOID, "none", 8.0),
        Scenario("sigmoid-idle", "the sigmoid step with the engine idling (12.5 Hz firing)",
                 lambda sec, seed: _SIGMOID, "idle", 8.0),
        Scenario("sigmoid-ride", "the sigmoid step on a riding scooter's floorboard (45 Hz firing, Figs. 7-14)",
                 lambda sec, seed: _SIGMOID, "ride", 8.0),
        Scenario("steps", "staircase 0, 10, -10, 25, 0 deg (sigmoid edges, 0.12 s width), no vibration",
                 lambda sec, seed: Steps(), "none", 14.0),
        Scenario("steps-ride", "the staircase with riding vibration",
                 lambda sec, seed: Steps(), "ride", 14.0),
        Scenario("sine", "10 deg, 0.5 Hz sine, no vibration",
                 lambda sec, seed: Sine(10.0, 0.5), "none", 20.0),
        Scenario("chirp", "5 deg chirp sweeping 0.2 -> 5 Hz over the run, through the ~2 Hz resonance",
                 lambda sec, seed: Chirp(5.0, 0.2, 5.0, sec), "none", 30.0),
        Scenario("calibration", "1.5 deg chirp sweeping 0.2 -> 5 Hz over the run with the potentiometer: "
                 "the calibration motion (the pendulum's swing stays small, its linear model valid)",
                 lambda sec, seed: Chirp(1.5, 0.2, 5.0, sec), "none", 10.0),
        Scenario("rider-lean", "band-limited random rider lean (0.03-0.6 Hz) up to +-40 deg, riding vibration",
                 lambda sec, seed: rider_lean(sec, seed), "ride", 60.0),
        Scenario("faults", "rider lean with 2 % frame loss, bad CRCs, counter jumps, garbage frames, "
                 "the IMU silent 10-12 s and the encoder silent 20-21.5 s; no potentiometer",
                 lambda sec, seed: rider_lean(sec, seed), "ride", 30.0, _faulty_sensors(),
                 FrameFaults(bad_crc_prob=0.005, counter_jump_prob=0.002, garbage_prob=0.002)),
        Scenario("bench", "rider lean with every sensor at 1 kHz (the speed benchmark)",
                 lambda sec, seed: rider_lean(sec, seed), "ride", 60.0, _benchmark_sensors()),
    )
}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; SimulationError naming it (and the choices) if unknown."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise SimulationError(
            f"unknown scenario {name!r} (choose from: {', '.join(SCENARIOS)})"
        ) from None
