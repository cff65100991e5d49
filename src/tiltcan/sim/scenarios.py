"""The scenario library: named motions with their vibration, duration and sensor setup."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from tiltcan.errors import SimulationError
from tiltcan.sim.motions import Chirp, Motion, Sigmoid, Sine, Static, Steps, aggressive_ride, rider_lean
from tiltcan.sim.sensors import EncoderSpec, FrameFaults, GyroSpec, SensorSuite, SpeedSpec, Timing, YawSpec
from tiltcan.sim.vehicle import VehicleMotion, levels

MotionFactory = Callable[[float, int], Motion]  # (seconds, seed) -> motion


@dataclass(frozen=True)
class Release:
    """How the pendulum starts: at ``phi_deg`` to the body (0 = along the body's down axis, as
    a pendulum held against its end stop by a bump lets go at power-up) turning at ``rate_dps``
    (absolute, deg/s). The default start (no Release) is hanging still, world-down."""

    phi_deg: float = 0.0
    rate_dps: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Release:
        """``PHI[,RATE]`` (deg, deg/s), or ``body`` for 0,0; SimulationError naming the text."""
        if text.strip() == "body":
            return cls()
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            values = []
        if not 1 <= len(values) <= 2 or not all(map(math.isfinite, values)):
            raise SimulationError(f"release: expected 'body' or PHI_DEG[,RATE_DPS], got {text!r}")
        return cls(*values)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    motion: MotionFactory
    vibration: str = "none"
    seconds: float = 10.0
    sensors: SensorSuite = field(default_factory=SensorSuite)
    faults: FrameFaults = field(default_factory=FrameFaults)
    release: Release | None = None  # None: the pendulum starts hanging still, world-down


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


def _vehicle_sensors(speed_scale: float = 1.0) -> SensorSuite:
    """A vehicle's sensors: the rig's, plus wheel speed (50 Hz) and a yaw gyro (100 Hz); no potentiometer."""
    return replace(SensorSuite(), pot=None, speed=SpeedSpec(scale=speed_scale), yaw=YawSpec())


_EDGE = 0.25  # s, logistic width of the path's curvature changes (10-90 % in 1.1 s)
_GO = 3.0  # s: every ride starts standing still (engine running), then pulls away at t = 3 s


def _pull_away(cruise: float, changes: tuple[tuple[float, float], ...] = ()):
    """Speed: 0 until ~2 s, up to ``cruise`` m/s around t = 3 s (peak 0.25 cruise / 0.4 m/s^2), then ``changes``."""
    return levels(0.0, ((_GO, cruise), *changes), 0.4)


def _steady_turn(lean_offset_deg: float = 0.0) -> VehicleMotion:
    """Pull away to 10 m/s; a 30 m radius turn from t = 6 s to 16 s (edge centres), straight again."""
    return VehicleMotion(_pull_away(10.0), levels(0.0, ((6.0, 1 / 30), (16.0, 0.0)), _EDGE),
                         lean_offset_deg=lean_offset_deg)


def _s_bend() -> VehicleMotion:
    """10 m/s; a 30 m radius at 6 s, flick to the other side at 10 s, straight at 14 s."""
    return VehicleMotion(_pull_away(10.0), levels(0.0, ((6.0, 1 / 30), (10.0, -1 / 30), (14.0, 0.0)), _EDGE))


def _roundabout() -> VehicleMotion:
    """10 m/s, slow to 7, deflect (40 m), three quarters round a 20 m radius, deflect out, speed up."""
    speed = _pull_away(10.0, ((5.5, 7.0), (21.0, 10.0)))
    curvature = levels(0.0, ((6.0, -1 / 40), (7.5, 1 / 20), (7.5 + 0.75 * 2 * 3.14159 * 20 / 7.0, -1 / 40),
                             (22.0, 0.0)), _EDGE)
    return VehicleMotion(speed, curvature)


def _braking_turn() -> VehicleMotion:
    """14 m/s into a 40 m radius (26.5 deg) at 6 s, braking to 7 m/s mid-turn (peak 3.5 m/s^2), out at 16 s."""
    return VehicleMotion(_pull_away(14.0, ((11.0, 7.0),)), levels(0.0, ((6.0, 1 / 40), (16.0, 0.0)), _EDGE))


def _stops() -> VehicleMotion:
    """Straight: pull away to 10 m/s and stop, three times (edges peak at 3.0 m/s^2: 10 / (4 x 0.83 s))."""
    speed = levels(0.0, ((3.0, 10.0), (10.0, 0.0), (16.0, 10.0), (23.0, 0.0), (29.0, 10.0), (36.0, 0.0)), 10.0 / 12.0)
    return VehicleMotion(speed, levels(0.0, (), _EDGE))


def _turns() -> VehicleMotion:
    """10 m/s; 30 m radius turns (18.8 deg) left, right, left, right, 10 s each with 6 s straights."""
    curve = levels(0.0, tuple((6.0 + 16.0 * i + dt, k) for i, sign in enumerate((1, -1, 1, -1))
                              for dt, k in ((0.0, sign / 30.0), (10.0, 0.0))), _EDGE)
    return VehicleMotion(_pull_away(10.0), curve)


def _biased_gyro(bias_dps: float = 0.8, walk: float = 0.01) -> SensorSuite:
    """The rig's sensors with a gyro bias of ``bias_dps`` and a ``walk`` deg/s/sqrt(s) random walk; no pot."""
    base = SensorSuite()
    return replace(base, pot=None, gyro=replace(base.gyro, bias_dps=bias_dps, bias_walk_dps_per_sqrt_s=walk))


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
        Scenario("calibration-holds", "still 40 s holds at -30, -10, 10 and 30 deg with the potentiometer: "
                 "the accelerometer's calibration (`tiltcan calibrate --fit accel`)",
                 lambda sec, seed: Steps((-30.0, -10.0, 10.0, 30.0), (0.0, 40.0, 80.0, 120.0), 0.15), "none", 160.0),
        Scenario("rider-lean", "band-limited random rider lean (0.03-0.6 Hz) up to +-40 deg, riding vibration",
                 lambda sec, seed: rider_lean(sec, seed), "ride", 60.0),
        Scenario("faults", "rider lean with 2 % frame loss, bad CRCs, counter jumps, garbage frames, "
                 "the IMU silent 10-12 s and the encoder silent 20-21.5 s; no potentiometer",
                 lambda sec, seed: rider_lean(sec, seed), "ride", 30.0, _faulty_sensors(),
                 FrameFaults(bad_crc_prob=0.005, counter_jump_prob=0.002, garbage_prob=0.002)),
        Scenario("turn", "vehicle: stand, pull away, a steady turn 10 m/s on 30 m radius (lean 18.8 deg) from "
                 "6 to 16 s, straight; riding vibration; VehicleSpeed 50 Hz, YawRate 100 Hz",
                 lambda sec, seed: _steady_turn(), "ride", 20.0, _vehicle_sensors()),
        Scenario("turn-hang-off", "the steady turn, the rider hanging off: the vehicle leans 6 deg less than "
                 "coordinated", lambda sec, seed: _steady_turn(-6.0), "ride", 20.0, _vehicle_sensors()),
        Scenario("turn-slip", "the steady turn with the rear wheel's speed 30 % high (spinning)",
                 lambda sec, seed: _steady_turn(), "ride", 20.0, _vehicle_sensors(1.3)),
        Scenario("s-bend", "vehicle: S-bend at 10 m/s, 30 m radii (+-18.8 deg), flick at 10 s; riding vibration",
                 lambda sec, seed: _s_bend(), "ride", 17.0, _vehicle_sensors()),
        Scenario("roundabout", "vehicle: slow to 7 m/s, deflect, 3/4 round a 20 m radius (14 deg), out, "
                 "speed up; riding vibration", lambda sec, seed: _roundabout(), "ride", 25.0, _vehicle_sensors()),
        Scenario("turn-braking", "vehicle: 14 m/s into a 40 m radius (26.5 deg), braking to 7 m/s mid-turn; "
                 "riding vibration", lambda sec, seed: _braking_turn(), "ride", 19.0, _vehicle_sensors()),
        Scenario("hold-disturbed", "power-up after a bump: still at 7.5 deg, the pendulum released along the "
                 "body (swings ~1 s), gyro bias 0.8 deg/s + 0.01 deg/s/sqrt(s) walk, harsh vibration "
                 "(accelerometer tilt ~40 deg RMS); no potentiometer (issue 24's hidden hold)",
                 lambda sec, seed: Static(7.5), "harsh", 8.0, _biased_gyro(), release=Release()),
        Scenario("rider-aggressive", "aggressive rider: flicks between -34 and +24 deg, rates up to 150 deg/s, "
                 "riding vibration, gyro bias 0.8 deg/s + walk; no potentiometer",
                 lambda sec, seed: aggressive_ride(sec, seed), "ride", 60.0, _biased_gyro()),
        Scenario("stops", "vehicle, straight: pull away to 10 m/s and stop, three times (peak 3 m/s^2; the "
                 "hinge calibration's log, `tiltcan calibrate --hinge LOG`); riding vibration",
                 lambda sec, seed: _stops(), "ride", 42.0, _vehicle_sensors()),
        Scenario("turns", "vehicle: 10 m/s, four 30 m radius turns (18.8 deg, yaw 19 deg/s) left/right, 10 s "
                 "each; riding vibration (identifies a tilted gyro's yaw cross-talk)",
                 lambda sec, seed: _turns(), "ride", 70.0, _vehicle_sensors()),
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
