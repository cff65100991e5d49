"""The test rig's mechanical parameters (paper Fig. 4 and Fig. 6).

A body turns about pivot P1 with a prescribed tilt theta(t). A pendulum hangs on
pivot P2, a distance ``l12`` from P1 along the body's up axis. The pendulum has
mass ``mass``, its centre of gravity at ``cg_distance`` (the paper's l_p) from P2,
moment of inertia ``inertia`` (I_p) about P2, viscous damping ``damping`` (C)
and a Coulomb friction torque ``coulomb`` at P2. The accelerometer sits on the
body at ``accel_lever`` (body-frame x, y from P1).

Units are SI throughout: kg, m, kg m^2, N m s/rad, N m, m/s^2.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from tiltcan.errors import SimulationError
from tiltcan.tomlfile import read_toml

STANDARD_GRAVITY = 9.80665  # m/s^2


@dataclass(frozen=True)
class Rig:
    """Pendulum-on-a-tilting-body rig. All values SI; see the module docstring."""

    mass: float = 0.060  # kg, pendulum mass m
    cg_distance: float = 0.045  # m, P2 -> pendulum CG, l_p
    inertia: float = 1.6e-4  # kg m^2, about P2, I_p
    damping: float = 8.0e-4  # N m s/rad, viscous at P2, C
    coulomb: float = 1.0e-5  # N m, Coulomb friction torque at P2
    l12: float = 0.20  # m, P1 -> P2 along the body's up axis
    accel_lever_x: float = 0.0  # m, accelerometer position, body x (lateral) from P1
    accel_lever_y: float = 0.20  # m, accelerometer position, body y (up) from P1
    gravity: float = STANDARD_GRAVITY  # m/s^2
    # 3-D mounting errors of a vehicle installation (docs/physics.md, "3-D mounting errors", M1-M4)
    hinge_yaw_deg: float = 0.0  # deg, the pendulum hinge yawed off the vehicle's roll axis
    gyro_tilt_deg: float = 0.0  # deg, the roll gyro's axis tilted toward the yaw gyro's axis
    pitch_deg_per_ms2: float = 0.0  # deg nose-down per m/s^2 of deceleration (the suspension's dive)

    def __post_init__(self) -> None:
        positive = ("mass", "cg_distance", "inertia", "gravity")
        non_negative = ("damping", "coulomb", "l12")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SimulationError(f"rig: {name} must be a positive number, got {value!r}")
        for name in non_negative:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise SimulationError(f"rig: {name} must be a number >= 0, got {value!r}")
        for name in ("accel_lever_x", "accel_lever_y"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise SimulationError(f"rig: {name} must be a finite number, got {value!r}")
        for name, limit in (("hinge_yaw_deg", 15.0), ("gyro_tilt_deg", 15.0), ("pitch_deg_per_ms2", 5.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and abs(value) <= limit):
                raise SimulationError(f"rig: {name} must be a number within +-{limit:g}, got {value!r}")
        if self.inertia < self.mass * self.cg_distance**2:
            raise SimulationError(
                f"rig: inertia {self.inertia!r} kg m^2 is below m*l_p^2 = "
                f"{self.mass * self.cg_distance**2:.3g} (parallel-axis theorem)"
            )

    # -- derived quantities ------------------------------------------------
    @property
    def gravity_torque(self) -> float:
        """m g l_p, N m: the restoring torque per radian at small angles."""
        return self.mass * self.gravity * self.cg_distance

    @property
    def natural_frequency(self) -> float:
        """Undamped small-angle natural angular frequency sqrt(m g l_p / I_p), rad/s."""
        return math.sqrt(self.gravity_torque / self.inertia)

    @property
    def natural_frequency_hz(self) -> float:
        """Undamped small-angle natural frequency, Hz."""
        return self.natural_frequency / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """zeta = C / (2 sqrt(I_p m g l_p))."""
        return self.damping / (2.0 * math.sqrt(self.inertia * self.gravity_torque))

    @property
    def percussion_length(self) -> float:
        """I_p / (m l_p), m: the l12 at which body rotation does not swing the pendulum."""
        return self.inertia / (self.mass * self.cg_distance)

    @property
    def friction_deadband(self) -> float:
        """Coulomb friction torque / (m g l_p), rad: the static error band of the pendulum."""
        return self.coulomb / self.gravity_torque

    def normalised(self) -> dict[str, float]:
        """The estimator parameters of eq. (20)-(21) and (23).

        ``{"damping": C/(m g l_p) [s], "inertia": I_p/(m g l_p) [s^2]}``.
        """
        return {
            "damping": self.damping / self.gravity_torque,
            "inertia": self.inertia / self.gravity_torque,
        }

    def params_toml(self) -> str:
        """The parameter file a perfect calibration would write for this rig.

        Same schema as ``config/params.toml``: the normalised damping and inertia,
        the pivot lever l12/g, and Algorithm 3's (K, L, M, N) = (damping, inertia,
        lever - inertia, 0), i.e. the exact coefficients of docs/physics.md.
        """
        n = self.normalised()
        lever = self.l12 / self.gravity
        return (
            "# Exact parameters of a simulated rig (what a perfect calibration would find).\n"
            "[meta]\n"
            f'source = "tiltcan.sim Rig(l12={self.l12:g} m, f_n={self.natural_frequency_hz:.3f} Hz)"\n\n'
            "[estimation.pendulum]\n"
            f"damping = {n['damping']!r}\n"
            f"inertia = {n['inertia']!r}\n"
            f"lever = {lever!r}\n\n"
            "[estimation.alg3]\n"
            f"k = {n['damping']!r}\n"
            f"l = {n['inertia']!r}\n"
            f"m = {lever - n['inertia']!r}\n"
            "n = 0.0\n"
        )

    def theta_ddot_coefficient(self) -> float:
        """(I_p - m l_p l12) / (m g l_p), s^2: the true coefficient of theta_dd (docs/physics.md, S4).

        Eq. (21) uses I_p / (m g l_p); that is right only for l12 = 0.
        """
        return (self.inertia - self.mass * self.cg_distance * self.l12) / self.gravity_torque

    def to_dict(self) -> dict[str, float]:
        """All parameters by field name (for the truth sidecar)."""
        return {k: float(v) for k, v in asdict(self).items()}

    def replace(self, **changes: float) -> Rig:
        """A copy with some fields changed (validated)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise SimulationError(f"rig: unknown parameter {sorted(unknown)[0]!r}")
        values = self.to_dict()
        values.update(changes)
        return Rig(**values)


RIG_KEYS: dict[str, str] = {
    "mass": "kg",
    "cg_distance": "m",
    "inertia": "kg m^2",
    "damping": "N m s/rad",
    "coulomb": "N m",
    "l12": "m",
    "accel_lever_x": "m",
    "accel_lever_y": "m",
    "gravity": "m/s^2",
    "hinge_yaw_deg": "deg",
    "gyro_tilt_deg": "deg",
    "pitch_deg_per_ms2": "deg per m/s^2 of deceleration",
}


def rig_from_mapping(values: dict[str, Any], source: str = "rig") -> Rig:
    """Build a Rig from a ``[rig]`` table; unknown keys or bad values raise SimulationError."""
    for key, value in values.items():
        if key not in RIG_KEYS:
            raise SimulationError(f"{source}: unknown rig key {key!r} (known: {', '.join(RIG_KEYS)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SimulationError(f"{source}: rig key {key!r} must be a number, got {value!r}")
    try:
        return Rig(**{k: float(v) for k, v in values.items()})
    except SimulationError as exc:
        raise SimulationError(f"{source}: {exc}") from exc


def load_rig(path: str | Path) -> Rig:
    """Read a rig TOML file (see ``config/rig.toml``): a ``[rig]`` table of SI values."""
    path = Path(path)
    data = read_toml(path, "rig file", SimulationError)
    extra = set(data) - {"rig"}
    if extra:
        raise SimulationError(f"{path}: unknown table or key {sorted(extra)[0]!r} (expected [rig])")
    table = data.get("rig", {})
    if not isinstance(table, dict):
        raise SimulationError(f"{path}: 'rig' must be a table")
    return rig_from_mapping(table, source=str(path))
