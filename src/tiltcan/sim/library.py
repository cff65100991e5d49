"""The evaluation library: scenario classes x vibration x rigs x seeds (issue 10).

No single tuning can game it: the motions span still holds (1-60 s, several angles),
slow ramps, sigmoid steps of both signs, staircases, a chirp through every rig's
resonance and random rider lean; each under no, idle and riding vibration; on three
rigs with different pendulums, Coulomb frictions and encoder resolutions; and every
random part (vibration, sensor noise, rider lean, step sizes) drawn from the seed.

    from tiltcan.sim.library import cases, TUNE_SEEDS, REPORT_SEEDS
    for case in cases(REPORT_SEEDS): result = case.simulate()

Seeds 0-1 are for tuning (``TUNE_SEEDS``), seeds 2-3 for the report (``REPORT_SEEDS``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from tiltcan.sim.motions import Chirp, Motion, Sigmoid, Static, Steps, SumOfMotions, rider_lean
from tiltcan.sim.rig import Rig
from tiltcan.sim.scenarios import Scenario
from tiltcan.sim.sensors import EncoderSpec, SensorSuite
from tiltcan.sim.simulator import SimResult, simulate

TUNE_SEEDS = (0, 1)
REPORT_SEEDS = (2, 3)
VIBRATIONS = ("none", "idle", "ride")


@dataclass(frozen=True)
class LibraryRig:
    name: str
    rig: Rig
    encoder_bits: int
    description: str


RIGS: tuple[LibraryRig, ...] = (
    LibraryRig("A", Rig(), 12, "the simulator's default rig: f_n 2.0 Hz, zeta 0.24, l12 0.20 m, 12-bit"),
    LibraryRig(
        "B",
        Rig(mass=0.10, cg_distance=0.06, inertia=4.5e-4, damping=2.5e-3, coulomb=6e-5, l12=0.15),
        14,
        "heavier, longer, better damped pendulum, 6x the friction, pivot below the IMU, 14-bit",
    ),
    LibraryRig(
        "C",
        Rig(mass=0.04, cg_distance=0.03, inertia=4.5e-5, damping=2.5e-4, coulomb=3e-6, l12=0.30),
        16,
        "short, light pendulum (f_n 2.6 Hz, zeta 0.17), pivot above the IMU, 16-bit",
    ),
)


@dataclass(frozen=True)
class Case:
    """One simulation of the library: scenario class, variant, vibration, rig, seed."""

    cls: str
    variant: str
    vibration: str
    rig: LibraryRig
    seed: int
    seconds: float
    lateral_ms2: float = 0.0

    @property
    def name(self) -> str:
        lat = f"-lat{self.lateral_ms2:g}" if self.lateral_ms2 else ""
        return f"{self.cls}/{self.variant}/{self.vibration}/{self.rig.name}/s{self.seed}{lat}"

    def motion(self) -> Motion:
        return _motion(self.cls, self.variant, self.seconds, self.seed, self.rig.rig)

    def simulate(self) -> SimResult:
        base = SensorSuite()
        sensors = replace(base, pendulum=replace(base.pendulum, bits=self.rig.encoder_bits), pot=None)
        motion = self.motion()
        scenario = Scenario(self.name, self.name, lambda sec, seed: motion, self.vibration, self.seconds, sensors)
        return simulate(scenario, seed=self.seed, rig=self.rig.rig, lateral_ms2=self.lateral_ms2)


def _rng(cls: str, variant: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([seed, sum(map(ord, cls)), sum(map(ord, variant))])


def _motion(cls: str, variant: str, seconds: float, seed: int, rig: Rig) -> Motion:
    rng = _rng(cls, variant, seed)
    if cls == "static":
        # a hold at the variant's angle after the pendulum settled in a steady lean
        return Static(float(variant.split("@")[1]))
    if cls == "ramp":
        rate = float(variant.rstrip("dps")) * (1 if rng.random() < 0.5 else -1)
        start = float(rng.uniform(-5, 5))
        return _Ramp(math.radians(start), math.radians(rate), 1.5, seconds - 1.5)
    if cls == "sigmoid":
        size = float(rng.uniform(8, 25)) * (1 if variant == "up" else -1)
        start = float(rng.uniform(-5, 5))
        width = float(rng.uniform(0.08, 0.25))
        return Sigmoid(start, start + size, 2.0 + float(rng.uniform(0, 1)), width)
    if cls == "staircase":
        levels = tuple(float(v) for v in np.cumsum(rng.uniform(-18, 18, 5)))
        levels = (0.0,) + tuple(max(-35.0, min(35.0, v)) for v in levels)
        times = tuple(1.5 + 2.0 * i for i in range(len(levels)))
        return Steps(levels, (0.0,) + times[:-1], float(rng.uniform(0.08, 0.2)))
    if cls == "chirp":
        f_n = rig.natural_frequency_hz
        return Chirp(float(rng.uniform(2, 5)), 0.2, 2.5 * f_n, seconds)
    if cls == "rider":
        return rider_lean(seconds, seed * 7 + len(variant), peak_deg=float(rng.uniform(20, 40)))
    raise ValueError(f"unknown scenario class {cls!r}")


@dataclass(frozen=True)
class _Ramp(Motion):
    """A constant-rate ramp from t0 to t1 with quintic-smooth corners (0.5 s)."""

    start: float
    rate: float
    t0: float
    t1: float

    def kinematics(self, t):  # type: ignore[override]
        c = 0.5  # corner duration, s
        th, w, a = (np.zeros_like(t) for _ in range(3))
        for t_start, sign in ((self.t0, 1.0), (self.t1, -1.0)):
            u = np.clip((t - t_start) / c, 0.0, 1.0)
            # velocity profile r * (10u^3 - 15u^4 + 6u^5), its integral and derivative
            v = 10 * u**3 - 15 * u**4 + 6 * u**5
            iv = c * (2.5 * u**4 - 3 * u**5 + u**6) + np.maximum(t - t_start - c, 0.0)
            dv = (30 * u**2 - 60 * u**3 + 30 * u**4) / c
            th += sign * self.rate * iv
            w += sign * self.rate * v
            a += sign * self.rate * dv
        return th + self.start, w, a


# class -> (variants, seconds)
CLASSES: dict[str, tuple[tuple[str, ...], float]] = {
    "static": (("hold1s@-12", "hold10s@7.5", "hold60s@20"), 0.0),  # seconds from the variant
    "ramp": (("2dps", "6dps"), 10.0),
    "sigmoid": (("up", "down"), 7.0),
    "staircase": (("a",), 12.0),
    "chirp": (("sweep",), 24.0),
    "rider": (("lean",), 30.0),
}
SETTLE_S = 4.0  # a static hold starts after the pendulum has settled from world-down


def static_seconds(variant: str) -> float:
    return SETTLE_S + float(variant.split("s@")[0].removeprefix("hold"))


def cases(seeds: Iterable[int] = REPORT_SEEDS, classes: Iterable[str] | None = None,
          vibrations: Iterable[str] = VIBRATIONS, rigs: Iterable[LibraryRig] = RIGS,
          lateral_ms2: float = 0.0) -> Iterator[Case]:
    """Every case of the library for these seeds (class, variant, vibration, rig, seed)."""
    seeds, vibrations, rigs = tuple(seeds), tuple(vibrations), tuple(rigs)
    for cls in classes or CLASSES:
        variants, seconds = CLASSES[cls]
        for variant in variants:
            sec = static_seconds(variant) if cls == "static" else seconds
            for vib in vibrations:
                for rig in rigs:
                    for seed in seeds:
                        yield Case(cls, variant, vib, rig, seed, sec, lateral_ms2)


def scored_from(case: Case) -> float:
    """Errors are scored after this time: 1 s of start-up, a static hold after it settled."""
    return SETTLE_S if case.cls == "static" else 1.0
