"""``run_batch``: the whole :class:`~tiltcan.estimation.bank.EstimatorBank` over whole arrays.

:class:`BatchBank` holds one :class:`BatchInputs` and caches what does not depend
on the parameters being fitted: acceptance and feed-order bookkeeping, the
differentiators per (window, prefilter, gap), the Kalman measurement plan, and the
last Kalman/model runs. A cost evaluation then redoes only what its parameters
touch: Algorithms 1-3 alone are closed forms on cached derivatives; the model's
K, L, J and the Kalman noises rerun the coupled recursion (``core.py``), for many
parameter sets at once with :meth:`BatchBank.run_many`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from tiltcan.estimation.algorithms import DEG, RAD
from tiltcan.estimation.batch.adaptive import adaptive_angles, sorted_unique
from tiltcan.estimation.batch.core import (
    Z_ALG3, Z_FIXED, Z_MODEL, Blocks, CoreSet, CoreTrace, blocks, regular_schedule, run_core, schedule,
)
from tiltcan.estimation.batch.frontend import local_quadratic, prefilter, segments, time_sums, window_slope
from tiltcan.estimation.batch.inputs import ACCEL, GYRO, PENDULUM, BatchInputs
from tiltcan.estimation.batch.output_filter import filter_held
from tiltcan.estimation.batch.result import ANGLES, VALUES, BatchResult, take
from tiltcan.estimation.settings import MEASUREMENTS, EstimationSettings


def accel_tilts(ax: NDArray[np.float64], ay: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eq. (1) per sample with the streaming bank's own scalar ``accel_tilt`` (libm's atan2).

    numpy's arctan2 differs from it in the last bit on some inputs; with the very same
    function the accelerometer tilt is bit-identical to the stream's, so the batch engine
    never has to fall back to the stream for a value of it near a rounding boundary
    (~0.08 us per sample: ``accel_tilt`` is libm's atan2 times RAD, the product done here)."""
    return np.fromiter(map(math.atan2, ax.tolist(), ay.tolist()), dtype=np.float64, count=ax.size) * RAD


Array = NDArray[np.float64]
Index = NDArray[np.int64]
_CORE_NAMES = frozenset({"kalman", "model", "rate", "gyro_bias"})
_CORE_CACHE = 8  # Kalman/model runs kept per bank
_PART_CACHE = 16  # differentiator pieces kept per bank


def _clipped_asin(x: Array) -> tuple[Array, NDArray[np.bool_]]:
    """``algorithms.clipped_asin`` on arrays: rad, and True where |x| > 1 was clipped."""
    clip = (x > 1.0) | (x < -1.0)
    return np.arcsin(np.clip(x, -1.0, 1.0)), clip


@dataclass(frozen=True)
class _Front:
    """What depends on the differentiators and the gap only, per used pendulum sample
    (``phi_d`` .. ``both``) or per used gyro sample (``gyro_gap``: its restarts)."""

    key: tuple[object, ...]
    phi_d: Array
    phi_dd: Array
    g_d: Array  # eq. 22 of the last gyro sample, at each pendulum sample
    g: Array  # the last gyro rate, at each pendulum sample
    alive: NDArray[np.bool_]  # the gyro is within gap_s (else alg2, alg3, model are nan)
    full: NDArray[np.bool_]  # the quadratic's window is full (else alg1 is nan)
    both: NDArray[np.bool_]  # alive, full and G_d known: alg2, alg3 computable
    gyro_gap: NDArray[np.bool_]


@dataclass(frozen=True)
class _Plan:
    serial: int  # identifies the plan in the recursion cache's keys
    valid: NDArray[np.bool_]  # the finite measurements it was built for
    meas: Index  # rows (into the measurement source's samples) the filter takes
    meas_t: list[float]
    meas_phi: list[float]
    role: list[int]  # 1 initialise, 2 update
    blocks: Blocks
    step_value: Index  # loop step (feed order) -> row of [gyro values, measurement values]
    step_at: Index  # per event: the last loop step at or before it (-1: none)
    step_gyro: Index  # per loop step: the last used gyro row at its event


class BatchBank:
    """A batch twin of ``EstimatorBank`` over one set of inputs; :meth:`run` per settings."""

    def __init__(self, inputs: BatchInputs) -> None:
        self.inputs = inputs
        pm, gm, am = inputs.masks()
        kind = inputs.kind
        rows = inputs.flat_rows()
        self.used = used = np.concatenate([pm, gm, am, np.zeros(inputs.other_t.size, dtype=bool)])[rows]
        self.t = np.concatenate([inputs.pendulum_t, inputs.gyro_t, inputs.accel_t, inputs.other_t])[rows]
        self.p_t, self.p_phi = inputs.pendulum_t[pm], inputs.pendulum_deg[pm]
        self.g_t, self.g_r = inputs.gyro_t[gm], inputs.gyro_dps[gm]
        self.a_theta = accel_tilts(inputs.accel_x[am], inputs.accel_y[am])  # eq. 1
        self.is_p = used & (kind == PENDULUM)
        self.is_g = used & (kind == GYRO)
        self.is_a = used & (kind == ACCEL)
        # per event: the last used row of each input (-1: none); summed as int64 (np.cumsum of
        # a bool mask gives the same int64 counts at half the speed)
        self.p_at = self.is_p.astype(np.int64).cumsum() - 1
        self.g_at = self.is_g.astype(np.int64).cumsum() - 1
        self.a_at = self.is_a.astype(np.int64).cumsum() - 1
        self.p_event = np.flatnonzero(self.is_p)  # per used pendulum sample: its event
        self.p_gyro = self.g_at[self.p_event]  # and the last used gyro row before it
        self._p_gyro_t = np.where(self.p_gyro >= 0, take(self.g_t, self.p_gyro), -np.inf)
        before = self.p_event - 1
        self._p_before = np.where(before >= 0, before, 0)  # the event before each pendulum sample
        self._fronts: dict[tuple[object, ...], _Front] = {}
        self._plans: dict[tuple[object, ...], list[_Plan]] = {}
        self._serial = 0
        self._cores: dict[tuple[object, ...], CoreTrace] = {}
        self._parts: dict[tuple[object, ...], Any] = {}
        # turn compensation (tiltcan.offline.turn.TurnTrace: beta, beta_lp, beta_rad, stiffness per
        # used pendulum sample, a_beta per used accel sample), added where EstimatorBank adds it
        self.turn: Any = None

    # -- what the parameters under fit do not touch ----------------------------------

    def _cached(self, key: tuple[object, ...], make: Callable[[], Any]) -> Any:
        hit = self._parts.get(key)
        if hit is None:
            if len(self._parts) >= _PART_CACHE:
                self._parts.pop(next(iter(self._parts)))
            hit = self._parts[key] = make()
        return hit

    def front(self, settings: EstimationSettings) -> _Front:
        """The differentiators for ``settings`` (cached: segments per gap, prefiltered inputs
        per prefilter, the quadratic's time sums per window)."""
        d = settings.differentiator
        gap = settings.gap_s
        key = (d.window, d.prefilter_hz, d.prefilter_order, gap)
        hit = self._fronts.get(key)
        if hit is not None:
            return hit
        (restart, pos), (grestart, gpos) = self._cached(
            ("seg", gap), lambda: (segments(self.p_t, gap), segments(self.g_t, gap)))
        y, gy = self._cached(("pre", d.prefilter_hz, d.prefilter_order, gap), lambda: (
            prefilter(self.p_t, self.p_phi, restart, d.prefilter_hz, d.prefilter_order),
            prefilter(self.g_t, self.g_r, grestart, d.prefilter_hz, d.prefilter_order)))
        ts = self._cached(("tsum", max(3, int(d.window)), gap), lambda: time_sums(self.p_t, pos, d.window))
        phi_d, phi_dd = local_quadratic(ts, y, self.p_t.size)
        g_d = take(window_slope(self.g_t, gy, gpos, d.window), self.p_gyro)
        alive = (self.p_t - self._p_gyro_t) <= gap
        full = ~np.isnan(phi_dd)
        hit = _Front(key, phi_d, phi_dd, g_d, take(self.g_r, self.p_gyro), alive, full,
                     alive & full & ~np.isnan(g_d), grestart)
        if len(self._fronts) >= _PART_CACHE:
            self._fronts.pop(next(iter(self._fronts)))
        self._fronts[key] = hit
        return hit

    def _plan(self, s: EstimationSettings, f: _Front) -> _Plan:
        """The measurements the Kalman filter takes and the gyro blocks between them: which
        measurements are valid (finite) depends on the data and the differentiators only,
        not on the parameters under fit."""
        m = s.kalman.measurement
        if m == "accel":
            meas_event = np.flatnonzero(self.is_a)
            meas_t = self.t[meas_event]
            valid = np.ones(meas_event.size, dtype=bool)
        else:
            meas_event = self.p_event
            meas_t = self.p_t
            valid = {"pendulum": np.ones(meas_event.size, dtype=bool), "alg1": f.full, "alg2": f.both,
                     "alg3": f.both, "model": f.alive}[m].copy()
        valid &= self.g_at[meas_event] >= 0  # the filter needs a gyro sample first
        # the plan depends on the gap, the schedule and which measurements are finite (often
        # not on the differentiators at all: the model's are finite whenever the gyro is alive)
        key = (s.gap_s, m, s.kalman.update_hz)
        for hit in self._plans.get(key, ()):
            if np.array_equal(hit.valid, valid):
                return hit
        vm = np.flatnonzero(valid)
        vt = meas_t[vm]
        in_order = bool((vt[1:] >= vt[:-1]).all())  # nan compares False: then the plain loop
        role = regular_schedule(vt, s.kalman.update_hz) if in_order else None
        if role is None:
            role = schedule(vt.tolist(), s.kalman.update_hz, in_order)
        taken = vm[role > 0]
        events = meas_event[taken]
        blk = blocks(self.g_t, self.g_r, f.gyro_gap, self.g_at[events])
        # loop steps in feed order: gyro rows (values 0..n-1), then the taken measurements (n..)
        step_event = np.concatenate([np.flatnonzero(self.is_g), events])
        order = np.argsort(step_event, kind="stable")
        step_of_event = np.full(self.t.size, -1, dtype=np.int64)
        step_of_event[step_event[order]] = np.arange(order.size)
        phi_taken = self.p_phi[taken] if m != "accel" else meas_t[taken]
        self._serial += 1
        plan = _Plan(self._serial, valid, taken, meas_t[taken].tolist(), phi_taken.tolist(), role[role > 0].tolist(), blk, order,
                     np.maximum.accumulate(step_of_event) if step_of_event.size else step_of_event,
                     self.g_at[step_event[order]])
        kept = self._plans.setdefault(key, [])
        if len(kept) >= _PART_CACHE:
            kept.pop(0)
        kept.append(plan)
        return plan

    # -- per parameter set ---------------------------------------------------------------

    def _closed(self, s: EstimationSettings, f: _Front) -> dict[str, Array]:
        """Algorithms 1-3 (eq. 20, 21, 30) per used pendulum sample; Algorithm 3 without N rate."""
        K, L, J = s.pendulum.damping, s.pendulum.inertia, s.pendulum.lever
        a3 = s.alg3
        phi, phi_d, phi_dd, g_d = self.p_phi, f.phi_d, f.phi_dd, f.g_d
        s1, c1 = _clipped_asin((K * phi_d + L * phi_dd) * DEG)  # eq. 20
        s2, c2 = _clipped_asin((K * phi_d + L * phi_dd - (L - J) * g_d) * DEG)  # eq. 21
        s3, c3 = _clipped_asin((a3.k * phi_d + a3.l * phi_dd + a3.m * g_d) * DEG)  # eq. 30
        return {
            "alg1": np.where(f.full, phi + s1 * RAD, np.nan),
            "alg2": np.where(f.both, phi + s2 * RAD, np.nan),
            "alg3_pre": np.where(f.both, phi + s3 * RAD, np.nan),
            "clipped": (c1 & f.full) | ((c2 | c3) & f.both),
        }

    def run(self, settings: EstimationSettings, names: Sequence[str] | None = None) -> BatchResult:
        """Every estimate after every event for ``settings`` (see :class:`BatchResult`).
        ``names``: only these values (of ``VALUES``); the Kalman/model recursion is skipped
        when none of kalman, model, rate, gyro_bias (or alg3 with N != 0) is asked for."""
        return self.run_many([settings], names)[0]

    def run_many(self, settings: Iterable[EstimationSettings], names: Sequence[str] | None = None
                 ) -> list[BatchResult]:
        """:meth:`run` for several parameter sets. Sets that share the differentiators and the
        Kalman measurement plan run the Kalman/model recursion together: its numpy passes take
        every set at once on a leading axis, only the short float loop over blocks is per set."""
        sets = list(settings)
        want = tuple(VALUES if names is None else names)
        for name in want:
            if name not in VALUES:
                raise KeyError(f"unknown estimate {name!r} (known: {', '.join(VALUES)})")
        prepared = []
        groups: dict[tuple[object, ...], list[int]] = {}
        for i, s in enumerate(sets):
            if s.kalman.measurement not in MEASUREMENTS:
                raise ValueError(f"unknown Kalman measurement {s.kalman.measurement!r}")
            f = self.front(s)
            closed = self._closed(s, f)
            core = bool(_CORE_NAMES.intersection(want)) or ("alg3" in want and s.alg3.n != 0.0)
            plan = self._plan(s, f) if core else None
            prepared.append((s, f, closed, plan))
            if plan is not None:
                groups.setdefault((plan.serial,), []).append(i)
        # IEEE arithmetic without warnings, as the stream's Python floats: a diverging probe
        # (e.g. a negative inertia) overflows to inf/nan quietly in both
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            traces = self._traces(prepared, groups)
            return [self._result(*prepared[i], traces.get(i), want) for i in range(len(sets))]

    def _core_key(self, s: EstimationSettings, f: _Front, plan: _Plan) -> tuple[object, ...]:
        """What the recursion depends on: the plan, the model and the filter, and the
        measurement's own parameters when it is one of Algorithms 1-3."""
        m = s.kalman.measurement
        return (plan.serial, s.pendulum, s.kalman, f.key if m in ("alg1", "alg2", "alg3") else None,
                s.alg3 if m == "alg3" else None, id(self.turn))

    def _traces(self, prepared: list, groups: dict[tuple[object, ...], list[int]]) -> dict[int, CoreTrace]:
        out: dict[int, CoreTrace] = {}
        for members in groups.values():
            todo = []
            for i in members:
                s, f, _, plan = prepared[i]
                hit = self._cores.get(self._core_key(s, f, plan))
                if hit is not None:
                    out[i] = hit
                else:
                    todo.append(i)
            if not todo:
                continue
            s0, f0, _, plan = prepared[todo[0]]
            m = s0.kalman.measurement
            mode = {"model": Z_MODEL, "alg3": Z_ALG3}.get(m, Z_FIXED)
            core_sets = []
            tt = self.turn
            for i in todo:
                s, _, closed, _ = prepared[i]
                src = {"accel": self.a_theta, "pendulum": self.p_phi, "model": self.p_phi,
                       "alg1": closed["alg1"], "alg2": closed["alg2"], "alg3": closed["alg3_pre"]}[m]
                if tt is not None:  # the bank's measurement in a turn: + beta, + LP(beta) for the pendulum
                    src = src + (tt.a_beta if m == "accel" else tt.beta_lp if m == "pendulum" else tt.beta)
                core_sets.append(CoreSet(s.pendulum, s.kalman, s.alg3.n, src[plan.meas].tolist()))
            meas_phi = plan.meas_phi if tt is None or m != "model" else (
                (self.p_phi + tt.beta_lp)[plan.meas].tolist())  # the model's z: phi + psi + LP(beta)
            for i, tr in zip(todo, run_core(plan.blocks, self.g_t, self.g_r, plan.meas_t, meas_phi, mode,
                                            plan.role, core_sets)):
                out[i] = tr
                s, f, _, plan_i = prepared[i]
                if len(self._cores) >= _CORE_CACHE:
                    self._cores.pop(next(iter(self._cores)))
                self._cores[self._core_key(s, f, plan_i)] = tr
        return out

    def _result(self, s: EstimationSettings, f: _Front, closed: dict[str, Array], plan: _Plan | None,
                trace: CoreTrace | None, want: tuple[str, ...]) -> BatchResult:
        a3 = s.alg3
        src: dict[str, tuple[Array, Index]] = {}
        pa = self.p_at
        tt = self.turn
        if "accel" in want:
            src["accel"] = (self.a_theta + tt.a_beta if tt is not None else self.a_theta, self.a_at)
        if "pendulum" in want:
            src["pendulum"] = (self.p_phi, pa)
        for name in ("alg1", "alg2"):
            if name in want:
                src[name] = (closed[name] + tt.beta if tt is not None else closed[name], pa)
        alg3 = closed["alg3_pre"]
        if trace is not None and plan is not None:
            st = plan.step_at
            kal = np.concatenate([trace.angle_g, trace.angle_m])[plan.step_value]
            bias = np.concatenate([trace.bias_g, trace.bias_m])[plan.step_value]
            bias0 = np.where(np.isnan(bias), 0.0, bias)
            if "alg3" in want:  # N times the rate with the bias in force as the sample arrived
                p_bias0 = np.where(self.p_event > 0, take(bias0, st[self._p_before]), 0.0)
                alg3 = alg3 + a3.n * (f.g - p_bias0)
            if "kalman" in want:
                src["kalman"] = (kal, st)
            if "model" in want:
                psi = (s.pendulum.damping * take(trace.x1, self.p_gyro) + s.pendulum.lever
                       * take(trace.x2, self.p_gyro)) * RAD
                model = self.p_phi + psi if tt is None else self.p_phi + psi + tt.beta_lp
                src["model"] = (np.where(f.alive, model, np.nan), pa)
            if "rate" in want:  # per loop step: every used gyro sample is one, so between an event
                # and its last step the gyro row and the bias stay those of the step (nan before any)
                src["rate"] = (self.g_r[plan.step_gyro] - bias0, st)
            if "gyro_bias" in want:
                src["gyro_bias"] = (bias, st)
        if "alg3" in want:
            src["alg3"] = (alg3 + tt.beta if tt is not None else alg3, pa)
        if "adaptive" in want:  # nan unless it is the primary, as the bank runs it
            src["adaptive"] = self._adaptive(s) if s.primary == "adaptive" else (
                np.zeros(0), np.full(self.t.size, -1, dtype=np.int64))
        src = {name: src[name] for name in VALUES if name in src}
        if s.output_filter.enabled:
            src.update(self._filtered(s, src))
        off = float(getattr(s, "mount_offset", 0.0))  # the mounting zero (issue 9's calibrate --zero)
        if off:  # EstimatorBank.estimates subtracts it from every angle it reports
            src.update({n: (src[n][0] - off, src[n][1]) for n in ANGLES if n in src})
        clip_event = np.zeros(self.t.size, dtype=bool)
        clip_event[self.p_event] = closed["clipped"]
        return BatchResult(self.t, src, clip_event, (a3.k, a3.l, a3.m, a3.n))

    def _adaptive(self, s: EstimationSettings) -> tuple[Array, Index]:
        """``adaptive`` after every used sample (its streaming object over them, exact; cached)."""
        key = ("adaptive", s.adaptive, s.pendulum, s.still, s.accel, s.gap_s, id(self.turn))
        return self._cached(key, lambda: (adaptive_angles(s, *self._used_samples(), turn=self._turn_columns()),
                                          np.cumsum(self.used) - 1))

    def adaptive_at(self, s: EstimationSettings, events: Index) -> Array:
        """``adaptive`` as the bank reports it right after each event of ``events`` (feed order;
        -1: before any), nan unless it is the primary. Runs the estimator once, reading it only
        there (the output FIR needs it after every sample: then through :meth:`run`)."""
        events = np.asarray(events, dtype=np.int64)
        if s.primary != "adaptive":
            return np.full(events.size, np.nan)
        if s.output_filter.enabled:
            return self.run(s, ("adaptive",))["adaptive"][events] if events.size else np.zeros(0)
        used_at = np.concatenate(([-1], np.cumsum(self.used) - 1))[events + 1]  # last used sample
        reads = sorted_unique(used_at[used_at >= 0])
        values = adaptive_angles(s, *self._used_samples(), reads=reads, turn=self._turn_columns())
        out = take(values, np.where(used_at >= 0, np.searchsorted(reads, used_at), -1))
        off = float(s.mount_offset)
        return out - off if off else out

    def _used_samples(self) -> tuple[NDArray[np.int8], Array, Array, Array]:
        """(kind, t, value, AccelY) of each used sample in feed order."""
        i = self.inputs
        ue = np.flatnonzero(self.used)
        rows = i.flat_rows()[ue]
        other = np.zeros(i.other_t.size)
        a = np.concatenate([i.pendulum_deg, i.gyro_dps, i.accel_x, other])[rows]
        b = np.concatenate([self._per_pendulum("beta_rad", np.nan), np.full(i.gyro_t.size, np.nan), i.accel_y,
                            other])[rows]  # a pendulum sample's b: beta (rad, AdaptiveTilt.on_pendulum)
        return i.kind[ue], self.t[ue], a, b

    def _per_pendulum(self, name: str, fill: float) -> Array:
        """The turn trace's ``name`` per pendulum row (used or not; ``fill`` where none)."""
        out = np.full(self.inputs.pendulum_t.size, fill)
        if self.turn is not None:
            out[self.inputs.masks()[0]] = getattr(self.turn, name)
        return out

    def _turn_columns(self) -> tuple[Array, Array] | None:
        """(stiffness, LP(beta)) per used sample in feed order (read at pendulum samples), or None."""
        if self.turn is None:
            return None
        i = self.inputs
        rows = i.flat_rows()[np.flatnonzero(self.used)]
        rest = np.zeros(i.gyro_t.size + i.accel_t.size + i.other_t.size)
        return (np.concatenate([self._per_pendulum("stiffness", 1.0), rest + 1.0])[rows],
                np.concatenate([self._per_pendulum("beta_lp", 0.0), rest])[rows])

    def _filtered(self, s: EstimationSettings, src: dict[str, tuple[Array, Index]]) -> dict[str, tuple[Array, Index]]:
        """The output FIR on each angle (channels are independent), per event."""
        names = [n for n in ANGLES if n in src]
        if not names:
            return {}
        held = np.column_stack([take(*src[n]) for n in names])  # after each event
        ue = np.flatnonzero(self.used)
        before = np.full((ue.size, held.shape[1]), np.nan)
        before[1:] = held[ue[:-1]]  # held just before each used sample: after the previous used one
        out = filter_held(s.output_filter, self.t[ue].tolist(), before)
        idx = np.cumsum(self.used) - 1
        return {n: (out[:, i].copy(), idx) for i, n in enumerate(names)}


def run_batch(settings: EstimationSettings, inputs: BatchInputs, names: Sequence[str] | None = None) -> BatchResult:
    """One batch evaluation of the whole bank (see :class:`BatchBank` to evaluate it many times)."""
    return BatchBank(inputs).run(settings, names)
