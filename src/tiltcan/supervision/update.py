"""One supervision update, a pure function of its inputs, written as an ask/tell
generator (:func:`steps`): it asks for batches of eq. 29 costs and is sent them, so the
pipeline can spread the work over the output ticks in slices, the same in ``run`` and
``process`` (:class:`tiltcan.supervision.supervisor.Supervisor`).

Per group (Algorithm 3's K, L, M, N; the model's damping, inertia, lever):

1. **guard**: the candidate found on the previous window is scored on this window's
   *fresh* part (samples after that window ended, which it was not fitted on) against
   the parameters in use. It is accepted only if it lies in the bounds and lowers
   eq. 29 there by at least ``min_gain`` (relative); otherwise the last good set stays.
2. **fit**: from the parameters in use after step 1, minimise eq. 29 over the whole
   window with the shared optimiser (:func:`tiltcan.calibration.optimize.newton_fd`,
   the paper's eq. 24-28 with safeguards), inside the bounds. The result is the next
   candidate -- applied only if the next window's fresh data confirms it.

No update is fitted while the window's gyro rate RMS is below ``min_rate_dps``: a
still body leaves every parameter unobservable (docs/estimators.md, "Live supervision").
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tiltcan.calibration.optimize import newton_steps
from tiltcan.supervision.cost import Eq29
from tiltcan.supervision.settings import ALG3_PARAMS, MODEL_PARAMS, SupervisionSettings
from tiltcan.supervision.window import Window

Params = dict[str, float]  # name -> value, names of ALG3_PARAMS and MODEL_PARAMS
BatchCost = Callable[[NDArray[np.float64]], NDArray[np.float64]]
# An update as an ask/tell generator: yields (cost, points) -- the rows of ``points`` to be
# evaluated by ``cost`` (a batch call) -- and is sent their costs; returns its result.
UpdateSteps = Generator[tuple[BatchCost, NDArray[np.float64]], NDArray[np.float64], object]


@dataclass(frozen=True)
class Job:
    window: Window
    fresh_from: float  # samples after this are fresh for the guard
    current: Params  # the last good set (in use)
    candidates: dict[str, Params]  # group -> candidate from the previous window
    settings: SupervisionSettings


@dataclass(frozen=True)
class GroupOutcome:
    verdict: str  # "accepted", "rejected: <why>", "none" (no candidate)
    cost: float  # eq. 29 on the fresh data for the set in use after the guard, deg/s
    candidate: Params | None  # for the next window
    fit: str = ""  # the optimiser's reason, or why no fit


@dataclass(frozen=True)
class Outcome:
    end: float  # the window's end
    params: Params  # the set in use after the guard (the last good set)
    groups: dict[str, GroupOutcome] = field(default_factory=dict)

    @property
    def accepted(self) -> bool:
        return any(g.verdict == "accepted" for g in self.groups.values())

    @property
    def candidates(self) -> dict[str, Params]:
        return {name: g.candidate for name, g in self.groups.items() if g.candidate is not None}


def _names(group: str, s: SupervisionSettings) -> tuple[str, ...]:
    if group == "alg3":
        return ALG3_PARAMS
    return MODEL_PARAMS if s.fit_lever else MODEL_PARAMS[:2]


def _cost_fn(group: str, job: Job, fixed: Params, names: tuple[str, ...], score_from: float) -> BatchCost:
    """F(P) over the free parameters ``names`` for a batch of rows, the rest from ``fixed``."""
    s, w = job.settings, job.window
    order = ALG3_PARAMS if group == "alg3" else MODEL_PARAMS
    idx = [order.index(n) for n in names]
    base = np.array([fixed[n] for n in order])
    eq29 = Eq29(w, group, s.residual_hz, score_from)

    def cost(P: NDArray[np.float64]) -> NDArray[np.float64]:
        P = np.atleast_2d(np.asarray(P, dtype=float))
        full = np.tile(base, (len(P), 1))
        full[:, idx] = P
        return np.asarray(eq29(full), dtype=float)

    return cost


def in_bounds(params: Params, s: SupervisionSettings) -> bool:
    return all(s.bounds.of(n)[0] <= v <= s.bounds.of(n)[1] for n, v in params.items())


def _ask(steps: Generator, cost: BatchCost) -> UpdateSteps:
    """The optimiser's requests tagged with their cost; costs sent back as it expects them
    (non-finite as +inf, as :func:`tiltcan.calibration.optimize.evaluate` gives)."""
    try:
        points = next(steps)
        while True:
            f = yield cost, points
            points = steps.send(np.where(np.isfinite(f), f, np.inf))
    except StopIteration as stop:
        return stop.value


def run_group_steps(group: str, job: Job) -> UpdateSteps:
    """Guard then fit for one group; returns (its outcome, the set in use after the guard)."""
    s, w = job.settings, job.window
    names = _names(group, s)
    current = dict(job.current)
    warm = w.start + (s.warmup_s if group == "model" else 0.0)
    fresh_from = max(job.fresh_from, warm)
    fresh_cost = _cost_fn(group, job, current, names, fresh_from)
    cand = job.candidates.get(group)
    verdict = "none"
    rows = [[current[n] for n in names]] + ([[cand[n] for n in names]] if cand is not None else [])
    scored = yield fresh_cost, np.array(rows)
    in_use_cost = float(scored[0])
    if cand is not None:
        c_cost = float(scored[1])
        if not in_bounds(cand, s):
            verdict = "rejected: out of bounds"
        elif not np.isfinite(c_cost) or not np.isfinite(in_use_cost):
            verdict = "rejected: no fresh data"
        elif c_cost > (1.0 - s.min_gain) * in_use_cost:
            verdict = f"rejected: fresh cost {c_cost:.4g} vs {in_use_cost:.4g} deg/s"
        else:
            verdict = "accepted"
            current.update(cand)
            in_use_cost = c_cost
    rate = w.pendulum["rate"]
    rms_rate = float(np.sqrt(np.mean(rate**2))) if len(rate) else 0.0
    if len(rate) < 100 or rms_rate < s.min_rate_dps:
        return GroupOutcome(verdict, in_use_cost, None, f"not fitted: gyro rate RMS {rms_rate:.2f} deg/s"), current
    lo = np.array([s.bounds.of(n)[0] for n in names])
    hi = np.array([s.bounds.of(n)[1] for n in names])
    x0 = np.clip([current[n] for n in names], lo, hi)
    dp = np.maximum(1e-3 * np.abs(x0), 1e-4 * (hi - lo))
    yield None, np.empty((0, len(names)))  # the fit's cost is prepared in a slice of its own
    fit_cost = _cost_fn(group, job, current, names, warm)
    res = yield from _ask(newton_steps(x0, lo, hi, dp=dp, max_iter=s.max_iterations), fit_cost)
    if not (res.cost < res.initial_cost):
        return GroupOutcome(verdict, in_use_cost, None, f"no lower cost found ({res.reason})"), current
    candidate = {n: float(v) for n, v in zip(names, res.x)}
    return GroupOutcome(verdict, in_use_cost, candidate, res.reason), current


def steps(job: Job) -> UpdateSteps:
    """The update for one window as an ask/tell generator (see ``UpdateSteps``); returns its :class:`Outcome`.

    Live supervision evaluates each request a few rows per output tick
    (:class:`tiltcan.supervision.supervisor.Supervisor`); :func:`compute` all at once."""
    groups = {}
    current = dict(job.current)
    for group, on in (("alg3", job.settings.fit_alg3), ("model", job.settings.fit_model)):
        if not on:
            continue
        sub = Job(job.window, job.fresh_from, current, job.candidates, job.settings)
        outcome, current = yield from run_group_steps(group, sub)
        groups[group] = outcome
    return Outcome(job.window.end, current, groups)


def compute(job: Job) -> Outcome:
    """The update for one window, every request evaluated at once."""
    gen = steps(job)
    try:
        cost, points = next(gen)
        while True:
            cost, points = gen.send(cost(points) if len(points) else np.empty(0))
    except StopIteration as stop:
        return stop.value  # type: ignore[no-any-return]
