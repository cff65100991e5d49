"""All estimators behind one streaming object: :class:`EstimatorBank`.

Feed it timestamped samples (s, deg, deg/s, m/s^2) with ``on_pendulum``,
``on_gyro`` and ``on_accel``; read the latest values with ``estimates()``.
Every input keeps its own clock: a sample whose time is not after the previous
one of the same input is ignored, as is a non-finite value. Work per sample is
O(1) (fixed windows).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from tiltcan.estimation.adaptive import AdaptiveTilt
from tiltcan.estimation.algorithms import accel_tilt, alg1, alg2, alg3
from tiltcan.estimation.channels import GyroChannel, PendulumChannel
from tiltcan.estimation.kalman import TiltKalman
from tiltcan.estimation.mounting import MountingCompensation
from tiltcan.estimation.output_filter import OutputFilter
from tiltcan.estimation.pendulum_model import PendulumModel
from tiltcan.estimation.settings import ESTIMATORS, MEASUREMENTS, EstimationSettings
from tiltcan.estimation.turn import TurnCompensation

_NAN = math.nan
_isfinite = math.isfinite
_INF = math.inf
# Kalman measurements taken from a pendulum sample, in the order on_pendulum offers them
_PENDULUM_MEASUREMENTS = ("pendulum", "alg1", "alg2", "alg3", "model")

_MEASUREMENT_REQUIRES: dict[str, frozenset[str]] = {
    "accel": frozenset({"accel"}),
    "pendulum": frozenset({"pendulum"}),
    "alg1": frozenset({"pendulum"}),
    "alg2": frozenset({"pendulum", "gyro"}),
    "alg3": frozenset({"pendulum", "gyro"}),
    "model": frozenset({"pendulum", "gyro"}),
    "adaptive": frozenset({"pendulum", "gyro"}),
}


def requires(name: str, settings: EstimationSettings | None = None) -> frozenset[str]:
    """Inputs the estimator ``name`` needs; the Kalman filter's depend on its measurement."""
    if name == "kalman":
        measurement = (settings or EstimationSettings()).kalman.measurement
        return frozenset({"gyro"}) | _MEASUREMENT_REQUIRES[measurement]
    if name in _MEASUREMENT_REQUIRES:
        return _MEASUREMENT_REQUIRES[name]
    raise KeyError(f"unknown estimator {name!r} (known: {', '.join(ESTIMATORS)}, model)")


# For the default settings; use requires(name, settings) for the Kalman filter's actual needs.
REQUIRES: dict[str, frozenset[str]] = {name: requires(name) for name in (*ESTIMATORS, "model")}

# angle outputs, in the order the output filter holds them
_ANGLES = ("accel", "pendulum", "alg1", "alg2", "alg3", "kalman", "model", "adaptive")


class Estimates(NamedTuple):
    """A snapshot of every estimate. Angles deg, rates deg/s; nan = not computable (yet).

    A named tuple, not a frozen dataclass: one is built per output tick, and a frozen
    dataclass's ``__init__`` costs a ``object.__setattr__`` per field.
    """

    accel: float = _NAN
    pendulum: float = _NAN
    alg1: float = _NAN
    alg2: float = _NAN
    alg3: float = _NAN
    kalman: float = _NAN
    model: float = _NAN  # gyro-driven pendulum model (not a TiltAlgorithms signal)
    rate: float = _NAN  # gyro minus the Kalman bias estimate, deg/s
    gyro_bias: float = _NAN  # deg/s
    k: float = _NAN
    l: float = _NAN
    m: float = _NAN
    n: float = _NAN
    supervision_cost: float = _NAN  # deg/s; nan until live supervision exists
    supervision_updates: int = 0
    adaptive: float = _NAN  # issue 10's estimator (docs/estimators.md); nan unless it is the primary

    def value(self, name: str) -> float:
        """The angle estimate called ``name`` (one of ESTIMATORS, or "model")."""
        if name not in _ANGLES:
            raise KeyError(f"unknown estimator {name!r} (known: {', '.join(ESTIMATORS)}, model)")
        return getattr(self, name)


class EstimatorBank:
    """Every estimator of ``docs/estimators.md``, updated sample by sample."""

    def __init__(self, settings: EstimationSettings) -> None:
        self._settings = settings
        self._asin_saturated = False
        self._accel_t = -math.inf
        self._accel = _NAN
        self._alg = [_NAN, _NAN, _NAN]  # alg1, alg2, alg3
        self._model = _NAN
        self._build_channels(settings)
        self._kalman = TiltKalman(settings.kalman)
        self._adaptive = AdaptiveTilt(settings.adaptive, settings.pendulum, settings.still, settings.accel)
        self._pmodel = PendulumModel(settings.pendulum)
        self._filter: OutputFilter | None = None
        self.turn: TurnCompensation | None = None  # VehicleSpeed x YawRate (estimation.turn.enabled)
        self.mounting: MountingCompensation | None = None  # the input stage for 3-D mounting errors (with turn)
        self._apply(settings)
        self.supervision_updates = 0
        self.supervision_cost = _NAN
        self.recorder = None  # live supervision's window (tiltcan.supervision.window.Recorder)

    # -- configuration ------------------------------------------------------------

    def _build_channels(self, s: EstimationSettings) -> None:
        self._pch = PendulumChannel(s.differentiator, s.gap_s)
        self._gch = GyroChannel(s.differentiator, s.gap_s)

    def _apply(self, s: EstimationSettings) -> None:
        self._settings = s
        self._gap = s.gap_s
        self._damping = s.pendulum.damping
        self._inertia = s.pendulum.inertia
        self._lever = s.pendulum.lever
        self._mount = s.mount_offset  # subtracted from every output angle (estimates())
        a3 = s.alg3
        self.set_alg3_params(a3.k, a3.l, a3.m, a3.n)
        if s.kalman.measurement not in MEASUREMENTS:
            raise ValueError(f"unknown Kalman measurement {s.kalman.measurement!r}")
        # which value of a pendulum sample the Kalman filter measures (-1: none, it is the accel)
        m = s.kalman.measurement
        self._z_index = _PENDULUM_MEASUREMENTS.index(m) if m in _PENDULUM_MEASUREMENTS else -1
        self._z_accel = m == "accel"
        self._kalman.configure(s.kalman)
        self._adaptive.configure(s.adaptive, s.pendulum, s.still, s.accel)
        # the adaptive estimator runs only as the primary (no cost to the other configurations)
        self._run_adaptive = s.primary == "adaptive"
        self._pmodel.configure(s.pendulum)
        if not s.turn.on:
            self.turn = None
        elif self.turn is not None:
            self.turn.configure(s.turn, s.pendulum)
        elif not s.turn.auto:  # true: from the start; auto: at the first speed or yaw sample (_turn_on)
            self.turn = TurnCompensation(s.turn, s.pendulum)
        if not (s.turn.on and s.mounting.active):
            self.mounting = None
        elif self.mounting is None:
            self.mounting = MountingCompensation(s.mounting, s.pendulum)
        else:
            self.mounting.configure(s.mounting, s.pendulum)
        of = s.output_filter
        if not of.enabled:
            self._filter = None
        elif self._filter is None or self._filter.settings != of:
            self._filter = OutputFilter(of, len(_ANGLES))

    @property
    def settings(self) -> EstimationSettings:
        return self._settings

    def reload(self, settings: EstimationSettings) -> None:
        """New parameters. Filter state (Kalman angle and bias, pendulum model) is kept;
        the differentiators restart only if their window, prefilter or gap changed."""
        old = self._settings
        if settings.differentiator != old.differentiator or settings.gap_s != old.gap_s:
            self._build_channels(settings)
        self._apply(settings)

    def set_alg3_params(self, k: float, l: float, m: float, n: float) -> None:
        """Swap Algorithm 3's K, L, M, N at run time (for live supervision, eq. 29)."""
        self._k, self._l, self._m, self._n = float(k), float(l), float(m), float(n)

    # -- inputs -------------------------------------------------------------------

    def _held(self) -> list[float]:
        a = self._alg
        return [self._accel, self._pch.phi, a[0], a[1], a[2], self._kalman.angle, self._model, self._adaptive.angle]

    def on_pendulum(self, t: float, phi_deg: float) -> None:
        pch = self._pch
        if not (_isfinite(phi_deg) and pch.t < t < _INF):
            return
        if self._filter is not None:
            self._filter.advance(t, self._held())
        turn = self.turn
        if self.mounting is not None:  # a yawed hinge's braking swing (M1)
            phi_deg = self.mounting.pendulum(t, phi_deg, turn.beta_lp if turn is not None else 0.0)
        pch.push(t, phi_deg)
        if turn is not None:  # the apparent vertical's tilt: beta for inversions, LP(beta) for the model
            turn.advance(t, phi_deg)
            beta, beta_lp = turn.beta, turn.beta_lp
        alg = self._alg
        phi_d, phi_dd = pch.phi_d, pch.phi_dd
        if phi_dd == phi_dd:  # the window is full
            alg[0], c1 = alg1(phi_deg, phi_d, phi_dd, self._damping, self._inertia)
        else:
            alg[0], c1 = _NAN, False
        gch = self._gch
        if t - gch.t <= self._gap:  # the gyro is alive
            g_d = gch.g_d
            if phi_dd == phi_dd and g_d == g_d:
                alg[1], c2 = alg2(phi_deg, phi_d, phi_dd, g_d, self._damping, self._inertia, self._lever)
                rate = gch.g - self._kalman.bias_or_zero
                alg[2], c3 = alg3(phi_deg, phi_d, phi_dd, g_d, rate, self._k, self._l, self._m, self._n)
                if self.recorder is not None:
                    self.recorder.on_pendulum(t, phi_deg, phi_d, phi_dd, g_d, rate)
                if c2 or c3:
                    self._asin_saturated = True
            else:
                alg[1] = alg[2] = _NAN
            psi = self._pmodel.psi_deg
            self._model = phi_deg + psi
        else:
            alg[1] = alg[2] = self._model = _NAN
        if c1:
            self._asin_saturated = True
        if self._run_adaptive:
            if turn is None:
                self._adaptive.on_pendulum(t, phi_deg)
            else:  # its model swings about the apparent vertical
                self._adaptive.on_pendulum(t, phi_deg, turn.beta_rad, turn.stiffness, beta_lp)
        i = self._z_index
        if turn is not None:
            alg[0] += beta
            alg[1] += beta
            alg[2] += beta
            self._model += beta_lp
            if i >= 0:
                self._kalman.on_measurement(t, (phi_deg + beta_lp, alg[0], alg[1], alg[2], self._model)[i])
        elif i >= 0:
            self._kalman.on_measurement(t, (phi_deg, alg[0], alg[1], alg[2], self._model)[i])

    def on_gyro(self, t: float, rate_dps: float) -> None:
        gch = self._gch
        if not (_isfinite(rate_dps) and gch.t < t < _INF):
            return
        if self._filter is not None:
            self._filter.advance(t, self._held())
        if self.mounting is not None:  # a tilted gyro's yaw cross-talk (M3)
            rate_dps = self.mounting.gyro(t, rate_dps)
        gch.push(t, rate_dps)
        kalman = self._kalman
        kalman.on_gyro(t, rate_dps, gch.gap)
        if self._run_adaptive:
            self._adaptive.on_gyro(t, rate_dps, gch.gap)
        self._pmodel.step(t, rate_dps - kalman.bias_or_zero, gch.gap)
        if self.recorder is not None:
            self.recorder.on_gyro(t, rate_dps - kalman.bias_or_zero)

    def on_accel(self, t: float, ax: float, ay: float) -> None:
        if not (self._accel_t < t < _INF and _isfinite(ax) and _isfinite(ay)):
            return
        if self._filter is not None:
            self._filter.advance(t, self._held())
        self._accel_t = t
        if self._run_adaptive:
            self._adaptive.on_accel(ax, ay)
        self._accel = theta = accel_tilt(ax, ay)  # eq. 1
        turn = self.turn
        if turn is not None:
            turn.on_accel(t, ax, ay)
            self._accel = theta = theta + turn.beta  # the accelerometer has no dynamics: beta itself
        if self._z_accel:
            self._kalman.on_measurement(t, theta)

    def _turn_on(self) -> TurnCompensation | None:
        """The compensator; under ``auto`` made at the first vehicle sample (before it the bank
        is exactly the pendulum-only one)."""
        turn = self.turn
        if turn is None and self._settings.turn.on:
            s = self._settings
            turn = self.turn = TurnCompensation(s.turn, s.pendulum)
        return turn

    def on_speed(self, t: float, speed_mps: float) -> None:
        """VehicleSpeed sample (m/s); ignored with ``estimation.turn.enabled`` false."""
        turn = self.turn if self.turn is not None else self._turn_on()
        if turn is not None:
            turn.on_speed(t, speed_mps)
        if self.mounting is not None:
            self.mounting.on_speed(t, speed_mps)

    def on_yaw(self, t: float, yaw_dps: float) -> None:
        """YawRate sample (deg/s, body up axis); ignored with ``estimation.turn.enabled`` false."""
        turn = self.turn if self.turn is not None else self._turn_on()
        if turn is not None:
            turn.on_yaw(t, yaw_dps)
        if self.mounting is not None:
            self.mounting.on_yaw(t, yaw_dps)

    # -- outputs ------------------------------------------------------------------

    def take_asin_saturated(self) -> bool:
        """True if any asin argument was clipped since the last call; clears the flag."""
        flag = self._asin_saturated
        self._asin_saturated = False
        return flag

    def estimates(self) -> Estimates:
        kalman = self._kalman
        g = self._gch.g
        bias = kalman.bias
        angles = self._filter.out if self._filter is not None else self._held()
        if self._mount:
            off = self._mount
            angles = [a - off for a in angles]
        return Estimates(
            accel=angles[0],
            pendulum=angles[1],
            alg1=angles[2],
            alg2=angles[3],
            alg3=angles[4],
            kalman=angles[5],
            model=angles[6],
            adaptive=angles[7],
            rate=g - kalman.bias_or_zero,
            gyro_bias=bias,
            k=self._k,
            l=self._l,
            m=self._m,
            n=self._n,
            supervision_cost=self.supervision_cost,
            supervision_updates=self.supervision_updates,
        )
