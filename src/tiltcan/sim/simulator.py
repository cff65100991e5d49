"""``simulate()``: physics + sensors for one scenario, as timestamped sample arrays."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tiltcan.errors import SimulationError
from tiltcan.sim import sensors as S
from tiltcan.sim.dynamics import DEFAULT_STEP, Trajectory, integrate, pivot_acceleration
from tiltcan.sim.mounting import roll_gyro_rate
from tiltcan.sim.rig import Rig
from tiltcan.sim.scenarios import Scenario, get_scenario
from tiltcan.sim.vehicle import apparent_vertical, turn_lateral
from tiltcan.sim.vibration import BaseVibration, generate, parse_vibration

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_SECONDS = 24 * 3600.0


@dataclass
class SimResult:
    """Sensor samples (each with its own receive timestamps, s) and the truth.

    Sensor arrays: ``pendulum_t, pendulum_deg``, ``gyro_t, gyro_dps``,
    ``accel_t, accel_x, accel_y`` (m/s^2), ``pot_t, pot_deg`` (empty without a
    potentiometer); ``*_seq`` are the sender's frame numbers (gaps = frames lost
    on the bus), ``*_sample_t`` the instants the physics was sampled.
    Truth on the uniform integration grid: ``t``, ``theta_deg``,
    ``theta_dot_dps``, ``theta_ddot`` (deg/s^2), ``phi_deg`` (pendulum angle
    relative to the body), ``psi_deg`` (absolute pendulum angle), ``pivot_ax``,
    ``pivot_ay`` (world-frame acceleration of P2, m/s^2).
    """

    scenario: str
    seconds: float
    seed: int
    vibration: str
    rig: Rig
    sensors: dict[str, object]
    faults: S.FrameFaults
    t: Array
    theta_deg: Array
    theta_dot_dps: Array
    theta_ddot: Array
    phi_deg: Array
    psi_deg: Array
    pivot_ax: Array
    pivot_ay: Array
    pendulum_t: Array
    pendulum_deg: Array
    pendulum_seq: IntArray
    pendulum_sample_t: Array
    gyro_t: Array
    gyro_dps: Array
    gyro_seq: IntArray
    gyro_sample_t: Array
    accel_t: Array
    accel_x: Array
    accel_y: Array
    accel_seq: IntArray
    accel_sample_t: Array
    pot_t: Array
    pot_deg: Array
    pot_seq: IntArray
    pot_sample_t: Array
    trajectory: Trajectory = field(repr=False)
    # a vehicle's optional inputs and its path truth (empty on a test rig)
    speed_t: Array = field(default_factory=lambda: np.zeros(0))
    speed_mps: Array = field(default_factory=lambda: np.zeros(0))
    speed_seq: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    speed_sample_t: Array = field(default_factory=lambda: np.zeros(0))
    yaw_t: Array = field(default_factory=lambda: np.zeros(0))
    yaw_dps: Array = field(default_factory=lambda: np.zeros(0))
    yaw_seq: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    yaw_sample_t: Array = field(default_factory=lambda: np.zeros(0))
    true_speed_mps: Array = field(default_factory=lambda: np.zeros(0))  # on the truth grid t
    true_yaw_rate_dps: Array = field(default_factory=lambda: np.zeros(0))  # r, about the world vertical
    apparent_vertical_deg: Array = field(default_factory=lambda: np.zeros(0))  # direction of f at P2

    def truth_at(self, t: Array) -> Array:
        """True tilt, deg, at arbitrary times (linear interpolation of the fine grid)."""
        return np.interp(np.asarray(t, dtype=float), self.t, self.theta_deg)


def simulate(
    scenario: str | Scenario = "sigmoid",
    seconds: float | None = None,
    vibration: str | None = None,
    seed: int = 0,
    rig: Rig | None = None,
    sensors: S.SensorSuite | None = None,
    faults: S.FrameFaults | None = None,
    step: float = DEFAULT_STEP,
    progress: Callable[[float], None] | None = None,
    lateral_ms2: float = 0.0,
) -> SimResult:
    """Simulate ``scenario`` (see ``SCENARIOS``) for ``seconds`` (default: the scenario's).

    ``vibration`` is a level name or custom spec (see ``parse_vibration``;
    default: the scenario's). All randomness comes from ``seed``. ``progress``
    is called with the completed fraction (0..1) during integration.
    ``scenario`` may also be a :class:`Scenario` object (the evaluation library's).
    ``lateral_ms2`` adds a constant world-lateral acceleration of the base (a steady
    turn's centripetal acceleration, uncompensated).
    """
    spec = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    scenario = spec.name
    seconds = spec.seconds if seconds is None else float(seconds)
    if not (math.isfinite(seconds) and 0 < seconds <= MAX_SECONDS):
        raise SimulationError(f"seconds must be in (0, {MAX_SECONDS:g}], got {seconds!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimulationError(f"seed must be an integer >= 0, got {seed!r}")
    vibration = spec.vibration if vibration is None else vibration
    profile = parse_vibration(vibration)
    rig = rig or Rig()
    suite = (sensors or spec.sensors).validate()
    frame_faults = (faults or spec.faults).validate()

    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(12)]
    motion = spec.motion(seconds, int(seed))
    base = generate(profile, seconds, streams[0])
    if lateral_ms2:
        if not math.isfinite(lateral_ms2):
            raise SimulationError(f"lateral_ms2 must be finite, got {lateral_ms2!r}")
        n = int(math.ceil((seconds + 0.1) / base.dt)) + 2 if base.ax.size == 0 else base.ax.size
        ax = base.ax if base.ax.size else np.zeros(n)
        ay = base.ay if base.ay.size else np.zeros(n)
        base = BaseVibration(base.dt, ax + float(lateral_ms2), ay)
    psi0 = psi_dot0 = 0.0
    if spec.release is not None:  # phi = theta - psi: released at phi_deg to the body
        psi0 = float(motion(np.zeros(1))[0][0]) - math.radians(spec.release.phi_deg)
        psi_dot0 = math.radians(spec.release.rate_dps)
    traj = integrate(rig, motion, base, seconds, step=step, psi0=psi0, psi_dot0=psi_dot0, progress=progress)

    def physics(t: Array) -> tuple[Array, Array, Array, Array, Array, Array]:
        th, thd, thdd = motion(t)
        bax, bay = base.at(t)
        if moving:  # the path's lateral acceleration at the IMU (docs/physics.md, V1-V2)
            bax = bax + turn_lateral(motion, t, th, rig.accel_lever_x, rig.accel_lever_y)
        return th, thd, thdd, bax, bay, traj.psi_at(t)

    moving = getattr(motion, "plane", None) is not None

    # pendulum encoder
    enc = S.schedule(suite.pendulum.timing, seconds, streams[1])
    th, _, _, _, _, psi = physics(enc.sample_t)
    pendulum_deg = S.encoder_reading(suite.pendulum, th - psi, streams[2])

    # gyro (g-sensitivity uses the specific force at the IMU's lever arm)
    gyr = S.schedule(suite.gyro.timing, seconds, streams[3])
    th, thd, thdd, bax, bay, _ = physics(gyr.sample_t)
    fx, _ = S.specific_force_body(th, thd, thdd, bax, bay, rig.accel_lever_x, rig.accel_lever_y, rig.gravity)
    rate = roll_gyro_rate(rig, motion, gyr.sample_t, th, thd)  # a tilted gyro, pitching (M3-M4)
    gyro_dps = S.gyro_reading(suite.gyro, gyr.sample_t, rate, fx, streams[4])

    # accelerometer
    acc = S.schedule(suite.accel.timing, seconds, streams[5])
    th, thd, thdd, bax, bay, _ = physics(acc.sample_t)
    fx, fy = S.specific_force_body(th, thd, thdd, bax, bay, rig.accel_lever_x, rig.accel_lever_y, rig.gravity)
    accel_x, accel_y = S.accel_reading(suite.accel, fx, fy, streams[6])

    # potentiometer
    if suite.pot is not None:
        pot = S.schedule(suite.pot.timing, seconds, streams[7])
        pot_deg = S.pot_reading(suite.pot, motion(pot.sample_t)[0], streams[8])
    else:
        empty = np.zeros(0)
        pot = S.Schedule(empty, empty, np.zeros(0, dtype=np.int64))
        pot_deg = empty

    bax, bay = base.at(traj.t)
    pax, pay = pivot_acceleration(rig, traj.theta, traj.theta_dot, traj.theta_ddot, bax, bay)
    vehicle: dict[str, Array] = {}
    if moving:
        pax = pax + turn_lateral(motion, traj.t, traj.theta, 0.0, rig.l12)
        v, r = motion.plane(traj.t)  # type: ignore[attr-defined]
        vehicle.update(true_speed_mps=v, true_yaw_rate_dps=np.degrees(r),
                       apparent_vertical_deg=np.degrees(apparent_vertical(motion, traj.t, traj.theta, rig.l12,
                                                                          rig.gravity)))
        if suite.speed is not None:
            spd = S.schedule(suite.speed.timing, seconds, streams[9])
            vehicle.update(speed_t=spd.receive_t, speed_seq=spd.seq, speed_sample_t=spd.sample_t,
                           speed_mps=S.speed_reading(suite.speed, spd.sample_t, traj.t, v))
        if suite.yaw is not None:
            yw = S.schedule(suite.yaw.timing, seconds, streams[10])
            th_y = motion(yw.sample_t)[0]
            r_y = motion.plane(yw.sample_t)[1]  # type: ignore[attr-defined]
            vehicle.update(yaw_t=yw.receive_t, yaw_seq=yw.seq, yaw_sample_t=yw.sample_t,
                           yaw_dps=S.yaw_reading(suite.yaw, yw.sample_t, r_y * np.cos(th_y), streams[11]))
    return SimResult(
        scenario=scenario,
        seconds=seconds,
        seed=int(seed),
        vibration=vibration,
        rig=rig,
        sensors=suite.describe(),
        faults=frame_faults,
        t=traj.t,
        theta_deg=np.degrees(traj.theta),
        theta_dot_dps=np.degrees(traj.theta_dot),
        theta_ddot=np.degrees(traj.theta_ddot),
        phi_deg=np.degrees(traj.phi),
        psi_deg=np.degrees(traj.psi),
        pivot_ax=pax,
        pivot_ay=pay,
        pendulum_t=enc.receive_t,
        pendulum_deg=pendulum_deg,
        pendulum_seq=enc.seq,
        pendulum_sample_t=enc.sample_t,
        gyro_t=gyr.receive_t,
        gyro_dps=gyro_dps,
        gyro_seq=gyr.seq,
        gyro_sample_t=gyr.sample_t,
        accel_t=acc.receive_t,
        accel_x=accel_x,
        accel_y=accel_y,
        accel_seq=acc.seq,
        accel_sample_t=acc.sample_t,
        pot_t=pot.receive_t,
        pot_deg=pot_deg,
        pot_seq=pot.seq,
        pot_sample_t=pot.sample_t,
        trajectory=traj,
        **vehicle,
    )
