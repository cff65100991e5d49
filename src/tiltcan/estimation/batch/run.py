"""``run_batch``: the whole :class:`~tiltcan.estimation.bank.EstimatorBank` over whole arrays.

:class:`BatchBank` holds one :class:`BatchInputs` and caches what does not depend
on the parameters being fitted (acceptance, feed-order bookkeeping, and the
differentiators per prefilter/window), so a calibration's cost evaluations only
redo the closed forms (Algorithms 1-3) and the Kalman/model recursion.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Iterable

import numpy as np
from numpy.typing import NDArray

from tiltcan.estimation.algorithms import DEG, RAD
from tiltcan.estimation.batch.core import Z_ALG3, Z_FIXED, Z_MODEL, Blocks, blocks, run_core, schedule
from tiltcan.estimation.batch.frontend import local_quadratic, prefilter, segments, window_slope
from tiltcan.estimation.batch.inputs import ACCEL, GYRO, PENDULUM, BatchInputs
from tiltcan.estimation.batch.output_filter import filter_held
from tiltcan.estimation.batch.result import ANGLES, BatchResult
from tiltcan.estimation.settings import MEASUREMENTS, EstimationSettings

Array = NDArray[np.float64]

# with_params keyword -> (settings table, field)
PARAMS: dict[str, tuple[str, str]] = {
    "damping": ("pendulum", "damping"),
    "inertia": ("pendulum", "inertia"),
    "lever": ("pendulum", "lever"),
    "k": ("alg3", "k"),
    "l": ("alg3", "l"),
    "m": ("alg3", "m"),
    "n": ("alg3", "n"),
    "window": ("differentiator", "window"),
    "prefilter_hz": ("differentiator", "prefilter_hz"),
    "prefilter_order": ("differentiator", "prefilter_order"),
    "gyro_noise": ("kalman", "gyro_noise"),
    "bias_walk": ("kalman", "bias_walk"),
    "measurement_noise": ("kalman", "measurement_noise"),
    "initial_bias": ("kalman", "initial_bias"),
    "update_hz": ("kalman", "update_hz"),
}


def with_params(settings: EstimationSettings, **params: float) -> EstimationSettings:
    """``settings`` with the named parameters replaced (keys of :data:`PARAMS`), unvalidated:
    a Newton step may probe outside the TOML bounds."""
    tables: dict[str, dict[str, float]] = {}
    for key, value in params.items():
        if key not in PARAMS:
            raise KeyError(f"unknown batch parameter {key!r} (known: {', '.join(PARAMS)})")
        table, name = PARAMS[key]
        tables.setdefault(table, {})[name] = value
    return dataclasses.replace(
        settings, **{t: dataclasses.replace(getattr(settings, t), **kv) for t, kv in tables.items()}
    )


def _clipped_asin(x: Array) -> tuple[Array, NDArray[np.bool_]]:
    """``algorithms.clipped_asin`` on arrays: rad, and True where |x| > 1 was clipped."""
    clip = (x > 1.0) | (x < -1.0)
    return np.arcsin(np.clip(x, -1.0, 1.0)), clip


def _last_before(flags: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Per event: how many flagged events up to and including it, minus one (-1: none yet)."""
    return np.cumsum(flags) - 1


def _take(values: Array, idx: NDArray[np.int64]) -> Array:
    """``values[idx]``, nan where ``idx == -1``."""
    return np.concatenate(([np.nan], values))[idx + 1]


@dataclass(frozen=True)
class _Front:
    """The differentiators' outputs on the used samples (depend on window, prefilter, gap)."""

    phi_d: Array
    phi_dd: Array
    g_d: Array
    gyro_gap: NDArray[np.bool_]


@dataclass(frozen=True)
class _Plan:
    meas: NDArray[np.int64]  # rows (into the measurement source's samples) the filter takes
    meas_t: list[float]
    meas_phi: list[float]
    role: list[int]  # 1 initialise, 2 update
    blocks: Blocks
    step_value: NDArray[np.int64]  # loop step (feed order) -> row of [gyro values, measurement values]
    step_at: NDArray[np.int64]  # per event: the last loop step at or before it (-1: none)


class BatchBank:
    """A batch twin of ``EstimatorBank`` over one set of inputs; :meth:`run` per settings."""

    def __init__(self, inputs: BatchInputs) -> None:
        self.inputs = inputs
        pm, gm, am = inputs.masks()
        kind, index = inputs.kind, inputs.index
        used = np.zeros(kind.size, dtype=bool)
        for code, mask in ((PENDULUM, pm), (GYRO, gm), (ACCEL, am)):
            sel = kind == code
            used[sel] = mask[index[sel]]
        self.used = used
        self.t = inputs.event_t()
        self.p_t, self.p_phi = inputs.pendulum_t[pm], inputs.pendulum_deg[pm]
        self.g_t, self.g_r = inputs.gyro_t[gm], inputs.gyro_dps[gm]
        self.a_theta = np.arctan2(inputs.accel_x[am], inputs.accel_y[am]) * RAD  # eq. 1
        self.is_p = used & (kind == PENDULUM)
        self.is_g = used & (kind == GYRO)
        self.is_a = used & (kind == ACCEL)
        self.p_at = _last_before(self.is_p)  # per event: last used pendulum row
        self.g_at = _last_before(self.is_g)
        self.a_at = _last_before(self.is_a)
        pe = np.flatnonzero(self.is_p)  # per used pendulum sample: its event, the gyro before it
        self.p_event = pe
        self.p_gyro = self.g_at[pe]
        g_last_t = _take(self.g_t, self.p_gyro)
        g_last_t[self.p_gyro < 0] = -np.inf
        self._p_gyro_t = g_last_t
        self._fronts: dict[tuple[object, ...], _Front] = {}
        self._plans: dict[tuple[object, ...], _Plan] = {}

    def front(self, settings: EstimationSettings) -> _Front:
        d = settings.differentiator
        key = (d.window, d.prefilter_hz, d.prefilter_order, settings.gap_s)
        hit = self._fronts.get(key)
        if hit is None:
            restart, pos = segments(self.p_t, settings.gap_s)
            y = prefilter(self.p_t, self.p_phi, restart, d.prefilter_hz, d.prefilter_order)
            phi_d, phi_dd = local_quadratic(self.p_t, y, pos, d.window)
            grestart, gpos = segments(self.g_t, settings.gap_s)
            gy = prefilter(self.g_t, self.g_r, grestart, d.prefilter_hz, d.prefilter_order)
            g_d = window_slope(self.g_t, gy, gpos, d.window)
            hit = self._fronts[key] = _Front(phi_d, phi_dd, g_d, grestart)
        return hit

    def _plan(self, s: EstimationSettings, f: _Front, alive: NDArray[np.bool_], full: NDArray[np.bool_],
              both: NDArray[np.bool_]) -> _Plan:
        """The measurements the Kalman filter takes and the gyro blocks between them: which
        measurements are valid (finite) depends on the data and the differentiators only."""
        d = s.differentiator
        m = s.kalman.measurement
        key = (d.window, d.prefilter_hz, d.prefilter_order, s.gap_s, m, s.kalman.update_hz)
        hit = self._plans.get(key)
        if hit is not None:
            return hit
        if m == "accel":
            meas_event = np.flatnonzero(self.is_a)
            meas_t = self.t[meas_event]
            valid = np.ones(meas_event.size, dtype=bool)
        else:
            meas_event = self.p_event
            meas_t = self.p_t
            valid = {"pendulum": np.ones(meas_event.size, dtype=bool), "alg1": full, "alg2": both,
                     "alg3": both, "model": alive}[m].copy()
        valid &= self.g_at[meas_event] >= 0  # the filter needs a gyro sample first
        vm = np.flatnonzero(valid)
        role = np.asarray(schedule(meas_t[vm].tolist(), s.kalman.update_hz), dtype=np.int64)
        taken = vm[role > 0]
        events = meas_event[taken]
        meas_gyro = self.g_at[events]
        blk = blocks(self.g_t, self.g_r, f.gyro_gap, meas_gyro)
        # loop steps in feed order: gyro rows (values 0..n-1), then the taken measurements (n..)
        step_event = np.concatenate([np.flatnonzero(self.is_g), events])
        step_value = np.arange(step_event.size)
        order = np.argsort(step_event, kind="stable")
        step_of_event = np.full(self.t.size, -1, dtype=np.int64)
        step_of_event[step_event[order]] = np.arange(order.size)
        phi_taken = self.p_phi[taken] if m != "accel" else meas_t[taken]
        plan = _Plan(taken, meas_t[taken].tolist(), phi_taken.tolist(), role[role > 0].tolist(), blk,
                     step_value[order], np.maximum.accumulate(step_of_event) if step_of_event.size else step_of_event)
        self._plans[key] = plan
        return plan

    def run(self, settings: EstimationSettings) -> BatchResult:
        """Every estimate after every event, for ``settings`` (see :class:`BatchResult`)."""
        s = settings
        if s.kalman.measurement not in MEASUREMENTS:
            raise ValueError(f"unknown Kalman measurement {s.kalman.measurement!r}")
        f = self.front(s)
        K, L, J = s.pendulum.damping, s.pendulum.inertia, s.pendulum.lever
        a3 = s.alg3
        phi, phi_d, phi_dd = self.p_phi, f.phi_d, f.phi_dd
        pg = self.p_gyro
        alive = (self.p_t - self._p_gyro_t) <= s.gap_s
        g_d = _take(f.g_d, pg)
        g = _take(self.g_r, pg)
        full = ~np.isnan(phi_dd)
        s1, c1 = _clipped_asin((K * phi_d + L * phi_dd) * DEG)  # eq. 20
        alg1 = np.where(full, phi + s1 * RAD, np.nan)
        c1 &= full
        both = alive & full & ~np.isnan(g_d)
        s2, c2 = _clipped_asin((K * phi_d + L * phi_dd - (L - J) * g_d) * DEG)  # eq. 21
        alg2 = np.where(both, phi + s2 * RAD, np.nan)
        s3, c3 = _clipped_asin((a3.k * phi_d + a3.l * phi_dd + a3.m * g_d) * DEG)  # eq. 30
        alg3_pre = np.where(both, phi + s3 * RAD, np.nan)  # + N * rate once the bias is known
        clipped = c1 | ((c2 | c3) & both)

        m = s.kalman.measurement
        plan = self._plan(s, f, alive, full, both)
        meas_z = {"accel": self.a_theta, "pendulum": phi, "alg1": alg1, "alg2": alg2, "alg3": alg3_pre,
                  "model": phi}[m][plan.meas]
        trace = run_core(
            plan.blocks, self.g_t, self.g_r, plan.meas_t, meas_z.tolist(), plan.meas_phi,
            {"model": Z_MODEL, "alg3": Z_ALG3}.get(m, Z_FIXED), plan.role, a3.n, s.pendulum, s.kalman,
        )
        # expand to every event: the loop step (gyro sample or taken measurement) at or before it
        st = plan.step_at
        kal = _take(np.concatenate([trace.angle_g, trace.angle_m])[plan.step_value], st)
        bias = _take(np.concatenate([trace.bias_g, trace.bias_m])[plan.step_value], st)
        bias0 = np.where(np.isnan(bias), 0.0, bias)
        # per used pendulum sample: the bias in force as it arrived (before its own Kalman update)
        before = self.p_event - 1
        p_bias0 = np.where(before >= 0, bias0[np.maximum(before, 0)], 0.0)
        alg3 = alg3_pre + a3.n * (g - p_bias0)
        psi = (K * _take(trace.x1, pg) + J * _take(trace.x2, pg)) * RAD
        model = np.where(alive, phi + psi, np.nan)

        pa = self.p_at
        values = {
            "accel": _take(self.a_theta, self.a_at),
            "pendulum": _take(phi, pa),
            "alg1": _take(alg1, pa),
            "alg2": _take(alg2, pa),
            "alg3": _take(alg3, pa),
            "kalman": kal,
            "model": _take(model, pa),
        }
        if s.output_filter.enabled:
            values.update(self._filtered(s, values))
        values["rate"] = _take(self.g_r, self.g_at) - bias0
        values["gyro_bias"] = bias
        clip_event = np.zeros(self.t.size, dtype=bool)
        clip_event[self.p_event] = clipped
        return BatchResult(self.t, values, clip_event, (a3.k, a3.l, a3.m, a3.n))

    def _filtered(self, s: EstimationSettings, values: dict[str, Array]) -> dict[str, Array]:
        held = np.column_stack([values[n] for n in ANGLES])  # after each event
        ue = np.flatnonzero(self.used)
        before = np.full((ue.size, held.shape[1]), np.nan)
        before[1:] = held[ue[:-1]]  # held just before each used sample: after the previous used one
        out = filter_held(s.output_filter, self.t[ue].tolist(), before)
        idx = _last_before(self.used)
        filtered = np.full(held.shape, np.nan)
        ok = idx >= 0
        filtered[ok] = out[idx[ok]]
        return {n: filtered[:, i] for i, n in enumerate(ANGLES)}

    def run_many(self, settings: Iterable[EstimationSettings]) -> list[BatchResult]:
        """:meth:`run` for several parameter sets; the differentiators are shared where equal."""
        return [self.run(s) for s in settings]


def run_batch(settings: EstimationSettings, inputs: BatchInputs) -> BatchResult:
    """One batch evaluation of the whole bank (see :class:`BatchBank` to evaluate it many times)."""
    return BatchBank(inputs).run(settings)
