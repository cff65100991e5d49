"""Prescribed body tilt theta(t) with analytic first and second derivatives.

Every motion is a callable object: ``motion(t) -> (theta, theta_dot, theta_ddot)``
in rad, rad/s, rad/s^2 for an array of times in seconds. Tilt is counter-clockwise
positive (paper Fig. 4). Derivatives are exact (differentiated by hand, checked
against finite differences in ``tests/sim/test_motions.py``), so the simulator
never differentiates numerically.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tiltcan.errors import SimulationError

Array = NDArray[np.float64]
Kinematics = tuple[Array, Array, Array]


def _zeros(t: Array) -> Array:
    return np.zeros_like(t, dtype=float)


class Motion:
    """Base class: override :meth:`kinematics`."""

    def kinematics(self, t: Array) -> Kinematics:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, t: ArrayLike) -> Kinematics:
        return self.kinematics(np.asarray(t, dtype=float))

    def __add__(self, other: Motion) -> Motion:
        return SumOfMotions((self, other))


@dataclass(frozen=True)
class Static(Motion):
    """A static hold at ``angle_deg``."""

    angle_deg: float = 0.0

    def kinematics(self, t: Array) -> Kinematics:
        return _zeros(t) + math.radians(self.angle_deg), _zeros(t), _zeros(t)


@dataclass(frozen=True)
class Sigmoid(Motion):
    """Logistic step (paper eq. A2, Fig. 5): start + (end - start) S((t - t0)/width).

    With S' = S(1 - S) and S'' = S(1 - S)(1 - 2S), the derivatives are exact.
    The 10-90 % rise time is 2 ln(9) width = 4.39 width.
    """

    start_deg: float = 0.0
    end_deg: float = 20.0
    t0: float = 2.0
    width: float = 0.15

    def __post_init__(self) -> None:
        if not self.width > 0:
            raise SimulationError(f"sigmoid: width must be > 0 s, got {self.width!r}")

    def kinematics(self, t: Array) -> Kinematics:
        x = (t - self.t0) / self.width
        s = 0.5 * (1.0 + np.tanh(0.5 * x))  # = 1/(1+exp(-x)), overflow-free
        ds = s * (1.0 - s)
        dds = ds * (1.0 - 2.0 * s)
        span = math.radians(self.end_deg - self.start_deg)
        theta = math.radians(self.start_deg) + span * s
        return theta, span * ds / self.width, span * dds / self.width**2


@dataclass(frozen=True)
class Steps(Motion):
    """A staircase of sigmoid steps: ``levels_deg[i]`` reached around ``times[i]``."""

    levels_deg: tuple[float, ...] = (0.0, 10.0, -10.0, 25.0, 0.0)
    times: tuple[float, ...] = (0.0, 2.0, 5.0, 8.0, 11.0)
    width: float = 0.12

    def __post_init__(self) -> None:
        if len(self.levels_deg) != len(self.times) or not self.levels_deg:
            raise SimulationError("steps: levels_deg and times must have the same, non-zero length")

    def kinematics(self, t: Array) -> Kinematics:
        theta = _zeros(t) + math.radians(self.levels_deg[0])
        rate, accel = _zeros(t), _zeros(t)
        for prev, level, t0 in zip(self.levels_deg, self.levels_deg[1:], self.times[1:], strict=False):
            th, w, a = Sigmoid(0.0, level - prev, t0, self.width).kinematics(t)
            theta += th
            rate += w
            accel += a
        return theta, rate, accel


@dataclass(frozen=True)
class Sine(Motion):
    """offset + amplitude sin(2 pi f t + phase)."""

    amplitude_deg: float = 10.0
    frequency_hz: float = 0.5
    offset_deg: float = 0.0
    phase_rad: float = 0.0

    def kinematics(self, t: Array) -> Kinematics:
        w = 2.0 * math.pi * self.frequency_hz
        a = math.radians(self.amplitude_deg)
        arg = w * t + self.phase_rad
        return (
            math.radians(self.offset_deg) + a * np.sin(arg),
            a * w * np.cos(arg),
            -a * w * w * np.sin(arg),
        )


@dataclass(frozen=True)
class Chirp(Motion):
    """Linear chirp A sin(p(t)), p = 2 pi (f0 t + k t^2 / 2), k = (f1 - f0)/duration.

    Sweeps the instantaneous frequency from ``f0_hz`` to ``f1_hz`` over ``duration``
    seconds (and keeps sweeping after it), through the pendulum's resonance when
    f0 < f_n < f1.
    """

    amplitude_deg: float = 5.0
    f0_hz: float = 0.2
    f1_hz: float = 5.0
    duration: float = 30.0

    def __post_init__(self) -> None:
        if not self.duration > 0:
            raise SimulationError(f"chirp: duration must be > 0 s, got {self.duration!r}")

    def kinematics(self, t: Array) -> Kinematics:
        k = (self.f1_hz - self.f0_hz) / self.duration
        phase = 2.0 * math.pi * (self.f0_hz * t + 0.5 * k * t * t)
        omega = 2.0 * math.pi * (self.f0_hz + k * t)
        domega = 2.0 * math.pi * k
        a = math.radians(self.amplitude_deg)
        s, c = np.sin(phase), np.cos(phase)
        return a * s, a * omega * c, a * (domega * c - omega * omega * s)


@dataclass(frozen=True)
class SumOfSines(Motion):
    """sum_i A_i sin(w_i t + p_i): the building block of random motions."""

    amplitudes_rad: tuple[float, ...]
    omegas: tuple[float, ...]
    phases: tuple[float, ...]

    def kinematics(self, t: Array) -> Kinematics:
        theta, rate, accel = _zeros(t), _zeros(t), _zeros(t)
        for a, w, p in zip(self.amplitudes_rad, self.omegas, self.phases, strict=True):
            arg = w * t + p
            s, c = np.sin(arg), np.cos(arg)
            theta += a * s
            rate += a * w * c
            accel -= a * w * w * s
        return theta, rate, accel


def rider_lean(
    seconds: float,
    seed: int = 0,
    peak_deg: float = 40.0,
    band_hz: tuple[float, float] = (0.03, 0.6),
    components: int = 12,
) -> SumOfSines:
    """Band-limited random "rider lean": a seeded sum of sines scaled so max |theta| = peak_deg.

    Frequencies are drawn uniformly in ``band_hz`` with a 1/f amplitude roll-off
    (slow leans large, quick corrections small); the peak over [0, seconds] is
    exactly ``peak_deg``.
    """
    if not 0 < band_hz[0] < band_hz[1]:
        raise SimulationError(f"rider-lean: band must be 0 < f_lo < f_hi, got {band_hz!r}")
    if not 0 < abs(peak_deg) <= 90:
        raise SimulationError(f"rider-lean: peak_deg must be in (0, 90], got {peak_deg!r}")
    rng = np.random.default_rng([seed, 0x1EA9])
    freqs = rng.uniform(band_hz[0], band_hz[1], components)
    amps = 1.0 / freqs
    phases = rng.uniform(0.0, 2.0 * math.pi, components)
    raw = SumOfSines(tuple(amps), tuple(2 * math.pi * freqs), tuple(phases))
    grid = np.linspace(0.0, max(seconds, 1.0), int(max(seconds, 1.0) * 50) + 2)
    peak = float(np.max(np.abs(raw(grid)[0])))
    scale = math.radians(peak_deg) / peak
    return SumOfSines(tuple(a * scale for a in amps), raw.omegas, raw.phases)


@dataclass(frozen=True)
class SumOfMotions(Motion):
    """Superposition of motions (derivatives add)."""

    parts: Sequence[Motion] = field(default_factory=tuple)

    def kinematics(self, t: Array) -> Kinematics:
        theta, rate, accel = _zeros(t), _zeros(t), _zeros(t)
        for part in self.parts:
            th, w, a = part.kinematics(t)
            theta += th
            rate += w
            accel += a
        return theta, rate, accel


@dataclass(frozen=True)
class Flicks(Motion):
    """Lean changes of their own speed: ``levels_deg[0]``, then each later level reached around
    ``times[i]`` by a logistic step of width ``widths[i]`` (peak rate = step / (4 width))."""

    levels_deg: tuple[float, ...]
    times: tuple[float, ...]
    widths: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (len(self.levels_deg) == len(self.times) == len(self.widths)) or not self.levels_deg:
            raise SimulationError("flicks: levels_deg, times and widths must have the same, non-zero length")

    def kinematics(self, t: Array) -> Kinematics:
        theta = _zeros(t) + math.radians(self.levels_deg[0])
        rate, accel = _zeros(t), _zeros(t)
        for prev, level, t0, w in zip(self.levels_deg, self.levels_deg[1:], self.times[1:], self.widths[1:],
                                      strict=False):
            th, r, a = Sigmoid(0.0, level - prev, t0, w).kinematics(t)
            theta += th
            rate += r
            accel += a
        return theta, rate, accel


def aggressive_ride(
    seconds: float,
    seed: int = 0,
    low_deg: float = -34.0,
    high_deg: float = 24.0,
    peak_rate_dps: float = 150.0,
    wobble_deg: float = 2.0,
) -> Motion:
    """An aggressive rider: side-to-side flicks between leans in [low_deg, high_deg], held 1.2-4 s.

    Each flick's peak rate is drawn in [0.45, 1] ``peak_rate_dps``; the first flick to each side
    goes to the extreme (so every ride leans past ``low_deg`` and ``high_deg``) and one flick
    has exactly ``peak_rate_dps``. A seeded band-limited wobble (0.2-1.5 Hz, peak ``wobble_deg``)
    rides on top, so holds are not perfectly still. Rates add: the wobble's few deg/s on top
    of the flicks.
    """
    if not low_deg < 0.0 < high_deg:
        raise SimulationError(f"aggressive ride: need low_deg < 0 < high_deg, got {low_deg!r}, {high_deg!r}")
    rng = np.random.default_rng([seed, 0xA66])
    levels, times, widths = [float(rng.uniform(-5.0, 5.0))], [0.0], [1.0]
    t, side, first = 1.0 + float(rng.uniform(0.0, 1.0)), 1 if rng.random() < 0.5 else -1, {1: True, -1: True}
    fast = int(rng.integers(1, 6))  # the flick with the full peak rate
    while t < seconds - 1.0:
        extreme = high_deg if side > 0 else low_deg
        level = extreme if first[side] else extreme * float(rng.uniform(0.35, 1.0))
        first[side] = False
        step = abs(level - levels[-1])
        rate = peak_rate_dps if len(levels) == fast else peak_rate_dps * float(rng.uniform(0.45, 1.0))
        levels.append(level)
        times.append(t)
        widths.append(max(step / (4.0 * rate), 0.02))
        t += float(rng.uniform(1.2, 4.0))
        side = -side
    flicks = Flicks(tuple(levels), tuple(times), tuple(widths))
    if not wobble_deg:
        return flicks
    return SumOfMotions((flicks, rider_lean(seconds, seed * 31 + 5, wobble_deg, (0.2, 1.5), 8)))
