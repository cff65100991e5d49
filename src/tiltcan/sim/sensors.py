"""Sensor models: what each node samples, when, and what reaches the bus.

Every node samples on its own clock (nominal rate times ``1 + clock_ppm 1e-6``,
random start phase) and its frame arrives ``latency + U(0, jitter)`` later; the
receive time is the frame's timestamp, the sample time is when the physics was
sampled. Frames may be lost on the bus (``loss_prob``; the sender's counter still
advances) and a node may drop out (``dropouts``: windows where it sends nothing).

* Pendulum encoder: phi quantised to ``bits`` (round to nearest count).
* Gyro: theta_dot + bias (initial + random walk) + white noise + g-sensitivity.
* Accelerometer at lever arm r on the body: specific force f = a_point - g_vec in
  body axes x = (cos th, sin th), y = (-sin th, cos th); noise and bias.
* Potentiometer at P1: theta + white noise (the rig's reference).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from tiltcan.errors import SimulationError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Timing:
    """When a node samples and when its frames arrive."""

    rate_hz: float = 500.0
    latency_s: float = 0.0002
    jitter_s: float = 0.0003
    clock_ppm: float = 0.0
    loss_prob: float = 0.0
    dropouts: tuple[tuple[float, float], ...] = ()  # (start, end) s, node silent

    def validate(self, name: str) -> None:
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 10000.0):
            raise SimulationError(f"{name}: rate_hz must be in [1, 10000], got {self.rate_hz!r}")
        if not 0.0 <= self.loss_prob < 1.0:
            raise SimulationError(f"{name}: loss_prob must be in [0, 1), got {self.loss_prob!r}")
        for key in ("latency_s", "jitter_s"):
            if not getattr(self, key) >= 0:
                raise SimulationError(f"{name}: {key} must be >= 0, got {getattr(self, key)!r}")
        for start, end in self.dropouts:
            if not start < end:
                raise SimulationError(f"{name}: dropout window ({start}, {end}) must have start < end")


@dataclass(frozen=True)
class EncoderSpec:
    timing: Timing = field(default_factory=lambda: Timing(rate_hz=500.0, clock_ppm=40.0))
    bits: int = 12  # counts per turn = 2**bits
    noise_deg: float = 0.0  # RMS electrical noise before quantisation

    @property
    def resolution_deg(self) -> float:
        return 360.0 / 2**self.bits


@dataclass(frozen=True)
class GyroSpec:
    timing: Timing = field(default_factory=lambda: Timing(rate_hz=1000.0, clock_ppm=-25.0))
    bias_dps: float = 0.4  # initial bias, deg/s
    bias_walk_dps_per_sqrt_s: float = 0.005  # bias random walk
    noise_density_dps_per_sqrt_hz: float = 0.005  # white noise density
    g_sensitivity_dps_per_ms2: float = 0.01  # rate error per m/s^2 of lateral specific force


@dataclass(frozen=True)
class AccelSpec:
    timing: Timing = field(default_factory=lambda: Timing(rate_hz=1000.0, clock_ppm=-25.0))
    noise_density_ms2_per_sqrt_hz: float = 0.0015  # ~150 ug/sqrt(Hz)
    bias_x_ms2: float = 0.03
    bias_y_ms2: float = -0.02


@dataclass(frozen=True)
class PotSpec:
    timing: Timing = field(default_factory=lambda: Timing(rate_hz=100.0, clock_ppm=15.0))
    noise_deg: float = 0.03


@dataclass(frozen=True)
class SpeedSpec:
    """Wheel speed (ABS node): the mean speed over the last sample period (distance counted
    by the wheel's teeth over the period), quantised; lag = half the period + latency."""

    timing: Timing = field(default_factory=lambda: Timing(rate_hz=50.0, latency_s=0.002, jitter_s=0.002,
                                                          clock_ppm=60.0))
    resolution_mps: float = 1.0 / 36.0  # 0.1 km/h, a typical wheel-speed signal's step
    min_mps: float = 0.5  # below this (too few tooth edges per period) the node sends 0
    scale: float = 1.0  # measured / true: 1.3 = a rear wheel spinning 30 % fast


@dataclass(frozen=True)
class YawSpec:
    """Yaw gyro on the body's up axis: r cos(theta) + bias + white noise, saturating at full scale."""

    timing: Timing = field(default_factory=lambda: Timing(rate_hz=100.0, latency_s=0.001, jitter_s=0.001,
                                                          clock_ppm=-30.0))
    bias_dps: float = 0.3
    bias_walk_dps_per_sqrt_s: float = 0.005
    noise_density_dps_per_sqrt_hz: float = 0.01
    full_scale_dps: float = 250.0


@dataclass(frozen=True)
class SensorSuite:
    pendulum: EncoderSpec = field(default_factory=EncoderSpec)
    gyro: GyroSpec = field(default_factory=GyroSpec)
    accel: AccelSpec = field(default_factory=AccelSpec)
    pot: PotSpec | None = field(default_factory=PotSpec)
    speed: SpeedSpec | None = None  # a vehicle's optional inputs (None on a test rig)
    yaw: YawSpec | None = None

    def validate(self) -> SensorSuite:
        self.pendulum.timing.validate("pendulum")
        self.gyro.timing.validate("gyro")
        self.accel.timing.validate("accel")
        if self.pot is not None:
            self.pot.timing.validate("pot")
        if self.speed is not None:
            self.speed.timing.validate("speed")
        if self.yaw is not None:
            self.yaw.timing.validate("yaw")
        if not 4 <= self.pendulum.bits <= 24:
            raise SimulationError(f"pendulum: bits must be in [4, 24], got {self.pendulum.bits!r}")
        return self

    def describe(self) -> dict[str, object]:
        """Plain-dict description (for SimResult.sensors and the truth sidecar)."""
        return asdict(self)


@dataclass(frozen=True)
class Schedule:
    """One node's frames: sample time, receive time and sender sequence number."""

    sample_t: Array
    receive_t: Array
    seq: NDArray[np.int64]


def schedule(timing: Timing, seconds: float, rng: np.random.Generator) -> Schedule:
    """Sample and receive times of the frames that reach the bus within [0, seconds)."""
    period = (1.0 / timing.rate_hz) * (1.0 - timing.clock_ppm * 1e-6)
    start = rng.uniform(0.0, period)
    n = max(int(math.ceil((seconds - start) / period)), 0)
    sample_t = start + np.arange(n) * period
    sample_t = sample_t[sample_t < seconds]
    sent = np.ones(sample_t.size, dtype=bool)
    for lo, hi in timing.dropouts:
        sent &= ~((sample_t >= lo) & (sample_t < hi))
    seq = np.cumsum(sent) - 1  # the sender's frame count: advances only when it sends
    arrived = sent & (rng.random(sample_t.size) >= timing.loss_prob)
    delay = timing.latency_s + rng.uniform(0.0, timing.jitter_s, sample_t.size)
    receive_t = np.maximum.accumulate(sample_t + delay)  # a node's frames stay in order
    keep = arrived & (receive_t < seconds)
    return Schedule(sample_t[keep], receive_t[keep], seq[keep].astype(np.int64))


def encoder_reading(spec: EncoderSpec, phi_rad: Array, rng: np.random.Generator) -> Array:
    """Encoder angle, deg: phi wrapped to [-180, 180), plus noise, rounded to counts."""
    phi_deg = np.degrees(phi_rad)
    if spec.noise_deg:
        phi_deg = phi_deg + rng.normal(0.0, spec.noise_deg, phi_deg.size)
    lsb = spec.resolution_deg
    wrapped = (phi_deg + 180.0) % 360.0 - 180.0
    return np.round(wrapped / lsb) * lsb


def gyro_reading(
    spec: GyroSpec, t: Array, theta_dot: Array, lateral_force: Array, rng: np.random.Generator
) -> Array:
    """Gyro rate, deg/s, at sample times t (bias random walk integrated along t)."""
    dt = np.diff(t, prepend=t[0] if t.size else 0.0)
    walk = np.cumsum(rng.normal(0.0, 1.0, t.size) * np.sqrt(np.maximum(dt, 0.0)))
    bias = spec.bias_dps + spec.bias_walk_dps_per_sqrt_s * walk
    sigma = spec.noise_density_dps_per_sqrt_hz * math.sqrt(spec.timing.rate_hz / 2.0)
    noise = rng.normal(0.0, sigma, t.size)
    return np.degrees(theta_dot) + bias + noise + spec.g_sensitivity_dps_per_ms2 * lateral_force


def specific_force_body(
    theta: Array,
    theta_dot: Array,
    theta_ddot: Array,
    base_ax: Array,
    base_ay: Array,
    lever_x: float,
    lever_y: float,
    gravity: float,
) -> tuple[Array, Array]:
    """Specific force f = a_point - g_vec at body point (lever_x, lever_y) from P1, body axes.

    a_point = a_P1 + theta_dd z x r - theta_d^2 r; in body axes the rotation terms
    are theta_dd (-r_y, r_x) - theta_d^2 (r_x, r_y). At rest: (g sin th, g cos th).
    """
    s, c = np.sin(theta), np.cos(theta)
    fy_world = base_ay + gravity
    w2 = theta_dot * theta_dot
    fx = base_ax * c + fy_world * s - theta_ddot * lever_y - w2 * lever_x
    fy = -base_ax * s + fy_world * c + theta_ddot * lever_x - w2 * lever_y
    return fx, fy


def accel_reading(spec: AccelSpec, fx: Array, fy: Array, rng: np.random.Generator) -> tuple[Array, Array]:
    """Accelerometer axes, m/s^2: specific force + bias + white noise."""
    sigma = spec.noise_density_ms2_per_sqrt_hz * math.sqrt(spec.timing.rate_hz / 2.0)
    return (
        fx + spec.bias_x_ms2 + rng.normal(0.0, sigma, fx.size),
        fy + spec.bias_y_ms2 + rng.normal(0.0, sigma, fy.size),
    )


def speed_reading(spec: SpeedSpec, sample_t: Array, grid_t: Array, grid_v: Array) -> Array:
    """Wheel speed, m/s: distance over the last period / period, times ``scale``, quantised."""
    dist = np.concatenate(([0.0], np.cumsum(0.5 * (grid_v[1:] + grid_v[:-1]) * np.diff(grid_t))))
    period = 1.0 / spec.timing.rate_hz
    before = sample_t - period  # before t = 0 the vehicle ran at its initial speed
    travelled = np.interp(sample_t, grid_t, dist) - np.where(
        before < grid_t[0], grid_v[0] * (before - grid_t[0]), np.interp(before, grid_t, dist))
    mean = spec.scale * travelled / period
    mean = np.where(np.abs(mean) < spec.min_mps, 0.0, mean)
    return np.maximum(np.round(mean / spec.resolution_mps) * spec.resolution_mps, 0.0)


def yaw_reading(spec: YawSpec, t: Array, yaw_body: Array, rng: np.random.Generator) -> Array:
    """Yaw gyro, deg/s: the body-up component of the body's rate (r cos theta) + bias (initial +
    random walk) + noise, clipped at full scale."""
    dt = np.diff(t, prepend=t[0] if t.size else 0.0)
    walk = np.cumsum(rng.normal(0.0, 1.0, t.size) * np.sqrt(np.maximum(dt, 0.0)))
    bias = spec.bias_dps + spec.bias_walk_dps_per_sqrt_s * walk
    sigma = spec.noise_density_dps_per_sqrt_hz * math.sqrt(spec.timing.rate_hz / 2.0)
    value = np.degrees(yaw_body) + bias + rng.normal(0.0, sigma, yaw_body.size)
    return np.clip(value, -spec.full_scale_dps, spec.full_scale_dps)


def pot_reading(spec: PotSpec, theta: Array, rng: np.random.Generator) -> Array:
    """Potentiometer tilt, deg: theta + white noise."""
    return np.degrees(theta) + rng.normal(0.0, spec.noise_deg, theta.size)


@dataclass(frozen=True)
class FrameFaults:
    """Frame corruption applied after encoding (per-frame probabilities, every input message).

    * ``bad_crc_prob``: one payload bit flipped after E2E protection (CRC check fails).
    * ``counter_jump_prob``: the alive counter skips ahead 2..7 and the frame is
      re-protected (CRC valid, counter check reports a jump).
    * ``garbage_prob``: the payload replaced by random bytes, sometimes with a wrong DLC.
    """

    bad_crc_prob: float = 0.0
    counter_jump_prob: float = 0.0
    garbage_prob: float = 0.0

    @property
    def any(self) -> bool:
        return bool(self.bad_crc_prob or self.counter_jump_prob or self.garbage_prob)

    def validate(self) -> FrameFaults:
        for key, value in asdict(self).items():
            if not 0.0 <= value <= 1.0:
                raise SimulationError(f"faults: {key} must be in [0, 1], got {value!r}")
        return self
