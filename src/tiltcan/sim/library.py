"""The evaluation library: scenario classes x vibration x rigs x seeds (issue 10).

No single tuning can game it: the motions span still holds (1-60 s, several angles),
slow ramps, sigmoid steps of both signs, staircases, a chirp through every rig's
resonance and random rider lean; each under no, idle and riding vibration; on three
rigs with different pendulums, Coulomb frictions and encoder resolutions; and every
random part (vibration, sensor noise, rider lean, step sizes) drawn from the seed.

    from tiltcan.sim.library import cases, TUNE_SEEDS, REPORT_SEEDS
    for case in cases(REPORT_SEEDS): result = case.simulate()

Seeds 0-1 are for tuning (``TUNE_SEEDS``), seeds 2-3 for the report (``REPORT_SEEDS``).

Issue 24 widened it with two classes whose habits differ from the rest (``WIDENED``), on five
rigs (A-C plus D, a slow heavy pendulum with 4x A's friction deadband, and E, a stiff, lightly
damped one):

* ``hold``: still holds that start disturbed -- the pendulum released along the body
  (phi = 0 at t = 0, plus a kick of up to +-30 deg/s: power-up after a bump), so it swings
  for about a second; under no, idle, ride and ``harsh`` vibration (the accelerometer's tilt
  reads ~30-45 deg RMS); scored from 1 s (``scored_from``).
* ``aggressive``: 60 s rider rides of side-to-side flicks, leaning past -31..-36 and +20..+26
  deg, peak rates 130-155 deg/s, riding vibration.

In both, every case draws its own gyro (bias uniform in +-2 deg/s, a random walk of
0.003-0.02 deg/s/sqrt(s), g-sensitivity 0-0.02 deg/s per m/s^2: ``Case.gyro``), none of it
known to the estimators at start. The same cases from the command line::

    tiltcan simulate --case hold/8s@7.5/harsh/D/s2 -o hold.log
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from tiltcan.errors import SimulationError
from tiltcan.sim.motions import Chirp, Motion, Sigmoid, Static, Steps, aggressive_ride, rider_lean
from tiltcan.sim.rig import Rig
from tiltcan.sim.scenarios import Release, Scenario
from tiltcan.sim.sensors import GyroSpec, SensorSuite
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
# rigs of the widened classes only (the classes of issue 10 keep A-C and their figures)
WIDE_RIGS: tuple[LibraryRig, ...] = RIGS + (
    LibraryRig(
        "D",
        Rig(mass=0.15, cg_distance=0.05, inertia=9.5e-4, damping=5.0e-3, coulomb=1.2e-4, l12=0.10,
            accel_lever_x=-0.05, accel_lever_y=0.35),
        16,
        "slow heavy pendulum (f_n 1.4 Hz, zeta 0.30), friction deadband 0.09 deg (4x A), IMU off-centre, 16-bit",
    ),
    LibraryRig(
        "E",
        Rig(mass=0.03, cg_distance=0.02, inertia=1.456e-5, damping=4.7e-5, coulomb=2e-6, l12=0.05,
            accel_lever_x=0.03, accel_lever_y=0.12),
        12,
        "stiff, lightly damped pendulum (f_n 3.2 Hz, zeta 0.08), pivot close to the IMU, 12-bit",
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

    def _draws(self, what: str) -> np.random.Generator:
        """A generator of this case's own (every field of the name), for one kind of draw."""
        key = f"{self.cls}/{self.variant}/{self.vibration}/{self.rig.name}/{what}".encode()
        return np.random.default_rng([self.seed, zlib.crc32(key)])

    @property
    def gyro(self) -> GyroSpec:
        """The case's gyro: drawn per case in the widened classes, the default elsewhere."""
        base = GyroSpec()
        if self.cls not in WIDENED:
            return base
        rng = self._draws("gyro")
        return replace(base, bias_dps=float(rng.uniform(-2.0, 2.0)),
                       bias_walk_dps_per_sqrt_s=float(rng.uniform(0.003, 0.02)),
                       g_sensitivity_dps_per_ms2=float(rng.uniform(0.0, 0.02)))

    @property
    def release(self) -> Release | None:
        """A ``hold`` starts with the pendulum released along the body, kicked up to +-30 deg/s."""
        if self.cls != "hold":
            return None
        rng = self._draws("release")
        return Release(0.0, float(rng.uniform(-30.0, 30.0)))

    def scenario(self) -> Scenario:
        """The case as a :class:`Scenario` (what ``simulate()`` and ``tiltcan simulate --case`` run)."""
        base = SensorSuite()
        sensors = replace(base, pendulum=replace(base.pendulum, bits=self.rig.encoder_bits), pot=None,
                          gyro=self.gyro)
        motion = self.motion()
        return Scenario(self.name, self.name, lambda sec, seed: motion, self.vibration, self.seconds, sensors,
                        release=self.release)

    def simulate(self, **options: object) -> SimResult:
        """Simulate the case (``options``: more :func:`simulate` keywords, e.g. ``rig=``)."""
        options.setdefault("rig", self.rig.rig)
        return simulate(self.scenario(), seed=self.seed, lateral_ms2=self.lateral_ms2, **options)  # type: ignore[arg-type]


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
    if cls == "hold":
        return Static(float(variant.split("@")[1]))
    if cls == "aggressive":
        return aggressive_ride(seconds, seed * 7 + sum(map(ord, variant)), low_deg=float(rng.uniform(-36, -31)),
                               high_deg=float(rng.uniform(20, 26)), peak_rate_dps=float(rng.uniform(130, 155)))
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
    # issue 24's widened classes (WIDENED): disturbed starts, drawn gyros, rigs A-E
    "hold": (("8s@7.5", "8s@-18"), 8.0),
    "aggressive": (("a", "b"), 60.0),
}
WIDENED = ("hold", "aggressive")
CLASS_VIBRATIONS: dict[str, tuple[str, ...]] = {"hold": ("none", "idle", "ride", "harsh"), "aggressive": ("ride",)}
SETTLE_S = 4.0  # a static hold starts after the pendulum has settled from world-down


def static_seconds(variant: str) -> float:
    return SETTLE_S + float(variant.split("s@")[0].removeprefix("hold"))


def class_rigs(cls: str) -> tuple[LibraryRig, ...]:
    """The rigs a class runs on: A-E for the widened classes, A-C for the others."""
    return WIDE_RIGS if cls in WIDENED else RIGS


def cases(seeds: Iterable[int] = REPORT_SEEDS, classes: Iterable[str] | None = None,
          vibrations: Iterable[str] | None = None, rigs: Iterable[LibraryRig] | None = None,
          lateral_ms2: float = 0.0) -> Iterator[Case]:
    """Every case of the library for these seeds (class, variant, vibration, rig, seed).

    ``vibrations`` / ``rigs`` filter each class's own (None: all of them; a class's vibrations
    are ``CLASS_VIBRATIONS`` or ``VIBRATIONS``, its rigs :func:`class_rigs`)."""
    seeds = tuple(seeds)
    wanted_vib = None if vibrations is None else set(vibrations)
    wanted_rig = None if rigs is None else {r.name for r in rigs}
    for cls in classes or CLASSES:
        variants, seconds = CLASSES[cls]
        for variant in variants:
            sec = static_seconds(variant) if cls == "static" else seconds
            for vib in CLASS_VIBRATIONS.get(cls, VIBRATIONS):
                if wanted_vib is not None and vib not in wanted_vib:
                    continue
                for rig in class_rigs(cls):
                    if wanted_rig is not None and rig.name not in wanted_rig:
                        continue
                    for seed in seeds:
                        yield Case(cls, variant, vib, rig, seed, sec, lateral_ms2)


def case_by_name(name: str) -> Case:
    """The library case called ``name`` (``class/variant/vibration/rig/sSEED``, as ``Case.name``
    and the comparison's tables print it), with any seed; SimulationError naming what is wrong."""
    parts = name.strip().split("/")
    if len(parts) != 5 or not parts[4].startswith("s") or not parts[4][1:].isdigit():
        raise SimulationError(f"library case {name!r}: expected CLASS/VARIANT/VIBRATION/RIG/sSEED, "
                              "e.g. hold/8s@7.5/harsh/D/s2")
    cls, variant, vib, rig_name, seed = parts[0], parts[1], parts[2], parts[3], int(parts[4][1:])
    if cls not in CLASSES:
        raise SimulationError(f"library case {name!r}: unknown class {cls!r} (known: {', '.join(CLASSES)})")
    if variant not in CLASSES[cls][0]:
        raise SimulationError(f"library case {name!r}: unknown {cls} variant {variant!r} "
                              f"(known: {', '.join(CLASSES[cls][0])})")
    if vib not in CLASS_VIBRATIONS.get(cls, VIBRATIONS):
        raise SimulationError(f"library case {name!r}: {cls} has no vibration {vib!r} "
                              f"(known: {', '.join(CLASS_VIBRATIONS.get(cls, VIBRATIONS))})")
    rigs = {r.name: r for r in class_rigs(cls)}
    if rig_name not in rigs:
        raise SimulationError(f"library case {name!r}: {cls} has no rig {rig_name!r} (known: {', '.join(rigs)})")
    sec = static_seconds(variant) if cls == "static" else CLASSES[cls][1]
    return Case(cls, variant, vib, rigs[rig_name], seed, sec)


def scored_from(case: Case) -> float:
    """Errors are scored after this time: 1 s of start-up (a disturbed ``hold`` too, from its
    release), a settled ``static`` hold after its 4 s of settling."""
    return SETTLE_S if case.cls == "static" else 1.0
