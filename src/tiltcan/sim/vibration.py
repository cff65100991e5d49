"""Base (pivot P1) acceleration from a running single-cylinder engine.

The rig stands on a scooter floorboard (paper Sec. V): the floor, and with it the
body's pivot P1, is shaken in the world's vertical (y) and lateral (x) directions.
The acceleration is the sum of

* firing-frequency harmonics ``k * f_fire`` (k = 1, 2, ...) whose frequency
  wanders slowly (engine speed is never constant: +-``rpm_wander`` relative),
* broadband content: Gaussian noise band-limited to ``broadband_band`` Hz,

with amplitudes in m/s^2. Lateral components are the vertical ones times
``lateral_ratio`` with independent phases. Generated on a fine uniform grid and
linearly interpolated: the 4 kHz grid holds the integrator's half-steps exactly,
and elsewhere is accurate to ~0.7 % at 150 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
import scipy.fft
from numpy.typing import ArrayLike, NDArray

from tiltcan.errors import SimulationError

Array = NDArray[np.float64]

GRID_RATE_HZ = 4000.0


@dataclass(frozen=True)
class VibrationProfile:
    """Engine vibration level. Amplitudes are vertical, m/s^2 (sine amplitude / RMS)."""

    fire_hz: float = 0.0  # firing frequency, Hz
    harmonics: tuple[float, ...] = ()  # sine amplitude of harmonic k = 1, 2, ..., m/s^2
    broadband_rms: float = 0.0  # RMS of the band-limited noise, m/s^2
    broadband_lo: float = 5.0  # Hz
    broadband_hi: float = 150.0  # Hz
    lateral_ratio: float = 0.5  # lateral / vertical amplitude
    rpm_wander: float = 0.03  # relative slow wander of the engine speed

    @property
    def is_none(self) -> bool:
        return not any(self.harmonics) and self.broadband_rms == 0.0

    def validate(self) -> VibrationProfile:
        for name in ("fire_hz", "broadband_rms", "lateral_ratio", "rpm_wander", "broadband_lo"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise SimulationError(f"vibration: {name} must be >= 0, got {value!r}")
        if any(not (math.isfinite(a) and a >= 0) for a in self.harmonics):
            raise SimulationError(f"vibration: harmonics must be >= 0 m/s^2, got {self.harmonics!r}")
        if any(self.harmonics) and self.fire_hz <= 0:
            raise SimulationError("vibration: fire_hz must be > 0 when harmonics are given")
        if not self.broadband_lo < self.broadband_hi <= GRID_RATE_HZ / 4:
            raise SimulationError(
                f"vibration: need broadband_lo < broadband_hi <= {GRID_RATE_HZ / 4:g} Hz, "
                f"got {self.broadband_lo!r}..{self.broadband_hi!r}"
            )
        if self.fire_hz * len(self.harmonics) > GRID_RATE_HZ / 4:
            raise SimulationError(f"vibration: highest harmonic above the model's {GRID_RATE_HZ / 4:g} Hz limit")
        return self


VIBRATION_LEVELS: dict[str, VibrationProfile] = {
    "none": VibrationProfile(),
    # 1-cylinder 4-stroke idling at ~1500 rpm: firing at 12.5 Hz.
    "idle": VibrationProfile(fire_hz=12.5, harmonics=(1.5, 0.8, 0.4), broadband_rms=0.4),
    # Riding at ~5400 rpm: firing at 45 Hz, floorboard near 1 g peak.
    "ride": VibrationProfile(fire_hz=45.0, harmonics=(5.0, 2.5, 1.2, 0.6), broadband_rms=2.0),
    # The ride 1.4x harder (a stiffer mount, a rough road): the accelerometer's tilt atan2(ax, ay)
    # reads ~30-45 deg RMS at a 15 deg hold (ride: ~20), the issue-24 hidden holds' 40 deg.
    "harsh": VibrationProfile(fire_hz=45.0, harmonics=(7.0, 3.5, 1.7, 0.85), broadband_rms=2.8),
}

_FLOAT_KEYS = {f.name for f in fields(VibrationProfile)} - {"harmonics"}


def parse_vibration(spec: str) -> VibrationProfile:
    """A level name (``none``, ``idle``, ``ride``) or a custom ``[BASE:]key=value,...``.

    Custom keys are the :class:`VibrationProfile` fields; ``harmonics`` takes
    ``/``-separated amplitudes. Example: ``ride:fire_hz=40,broadband_rms=3`` or
    ``custom:fire_hz=30,harmonics=4/2/1``.
    """
    spec = spec.strip()
    if spec in VIBRATION_LEVELS:
        return VIBRATION_LEVELS[spec]
    base_name, _, body = spec.partition(":") if ":" in spec else ("custom", "", spec)
    if "=" not in body:
        raise SimulationError(
            f"unknown vibration level {spec!r} (use {', '.join(VIBRATION_LEVELS)} or key=value,...)"
        )
    if base_name == "custom":
        profile = VIBRATION_LEVELS["none"]
    elif base_name in VIBRATION_LEVELS:
        profile = VIBRATION_LEVELS[base_name]
    else:
        raise SimulationError(f"unknown vibration base level {base_name!r}")
    changes: dict[str, object] = {}
    for item in filter(None, (p.strip() for p in body.split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq:
            raise SimulationError(f"vibration: expected key=value, got {item!r}")
        try:
            if key == "harmonics":
                changes[key] = tuple(float(v) for v in value.split("/") if v.strip())
            elif key in _FLOAT_KEYS:
                changes[key] = float(value)
            else:
                raise SimulationError(
                    f"vibration: unknown key {key!r} (known: harmonics, {', '.join(sorted(_FLOAT_KEYS))})"
                )
        except ValueError as exc:
            raise SimulationError(f"vibration: {key} value {value!r} is not a number") from exc
    return replace(profile, **changes).validate()  # type: ignore[arg-type]


@dataclass(frozen=True)
class BaseVibration:
    """Sampled base acceleration (world frame, m/s^2) on a uniform grid from t = 0."""

    dt: float
    ax: Array
    ay: Array

    def at(self, t: ArrayLike) -> tuple[Array, Array]:
        """(a_x, a_y) of P1 at times t (linear interpolation; zero outside the grid)."""
        t = np.asarray(t, dtype=float)
        if self.ax.size == 0:
            return np.zeros_like(t), np.zeros_like(t)
        grid = np.arange(self.ax.size) * self.dt
        return (
            np.interp(t, grid, self.ax, left=0.0, right=0.0),
            np.interp(t, grid, self.ay, left=0.0, right=0.0),
        )


def _band_noise(n: int, dt: float, lo: float, hi: float, rms: float, rng: np.random.Generator) -> Array:
    if rms == 0.0 or n < 4:
        return np.zeros(n)
    m = scipy.fft.next_fast_len(n, real=True)
    spectrum = scipy.fft.rfft(rng.standard_normal(m))
    freqs = scipy.fft.rfftfreq(m, dt)
    spectrum[(freqs < lo) | (freqs > hi)] = 0.0
    noise = scipy.fft.irfft(spectrum, m)[:n]
    std = float(np.std(noise))
    return noise * (rms / std) if std > 0 else noise


def _engine_phase(n: int, dt: float, profile: VibrationProfile, rng: np.random.Generator) -> Array:
    """Firing phase 2 pi int f_fire dt, with a slow engine-speed wander (two sines < 0.5 Hz)."""
    t = np.arange(n) * dt
    wander = np.zeros(n)
    for _ in range(2):
        wander += np.sin(2 * math.pi * rng.uniform(0.05, 0.5) * t + rng.uniform(0, 2 * math.pi))
    freq = profile.fire_hz * (1.0 + 0.5 * profile.rpm_wander * wander)
    return 2 * math.pi * np.cumsum(freq) * dt


def _harmonics(phase: Array, amplitudes: tuple[float, ...], rng: np.random.Generator) -> Array:
    out = np.zeros(phase.size)
    for k, amp in enumerate(amplitudes, start=1):
        out += amp * np.sin(k * phase + rng.uniform(0, 2 * math.pi))
    return out


def generate(profile: VibrationProfile, seconds: float, rng: np.random.Generator) -> BaseVibration:
    """Sample the base acceleration for [0, seconds] (plus a margin) at 4 kHz."""
    profile.validate()
    dt = 1.0 / GRID_RATE_HZ
    if profile.is_none:
        return BaseVibration(dt, np.zeros(0), np.zeros(0))
    n = int(math.ceil((seconds + 0.1) * GRID_RATE_HZ)) + 2
    lo, hi = profile.broadband_lo, profile.broadband_hi
    ratio = profile.lateral_ratio
    phase = _engine_phase(n, dt, profile, rng) if any(profile.harmonics) else np.zeros(n)
    vertical = _harmonics(phase, profile.harmonics, rng)
    vertical += _band_noise(n, dt, lo, hi, profile.broadband_rms, rng)
    lateral = _harmonics(phase, tuple(a * ratio for a in profile.harmonics), rng)
    lateral += _band_noise(n, dt, lo, hi, profile.broadband_rms * ratio, rng)
    return BaseVibration(dt, lateral, vertical)
