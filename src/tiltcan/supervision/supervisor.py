"""The pipeline's side of live supervision: when to take a window, when each slice of
its fit runs, when to apply a result.

No threads, no processes and no clocks here: :meth:`Supervisor.on_tick` is called by the
pipeline after each output tick's frames are sent, with the pipeline's time. Every
``interval_s`` (the first once a whole window exists) it snapshots the last ``window_s``;
the update (:func:`tiltcan.supervision.update.steps`, an ask/tell generator) then advances
by one **slice per tick**: either the cost rows of at most ``slice_samples`` window samples
(rows x pendulum samples, at least one row) or one step of the optimiser between two
batches of points. The slice is counted in work, not time, so ``tiltcan run`` and
``tiltcan process`` run the same slices at the same ticks and give the same outputs;
and it runs after the tick's frames are sent, so it never precedes a deadline, and the
CPU is idle between ticks as without supervision (a slice is ~1 ms on this machine,
docs/benchmarks.md). The result is applied at the first tick at or after the snapshot's
time + ``apply_after_s`` at which it is finished (one finished later counts in ``late``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from tiltcan.supervision.params import Params, params_of, with_params
from tiltcan.supervision.settings import SupervisionSettings
from tiltcan.supervision.state import SavedState
from tiltcan.supervision.window import Recorder

if TYPE_CHECKING:
    from tiltcan.supervision.update import Outcome, UpdateSteps
    from tiltcan.estimation import EstimatorBank
    from tiltcan.estimation.settings import EstimationSettings

log = logging.getLogger(__name__)


class Supervisor:
    """Owns the window recorder (attached to the bank), the last good set, the update in
    progress and the pending candidates."""

    def __init__(
        self,
        settings: SupervisionSettings,
        params: Params,
        apply: Callable[[Params], None],
        on_update: Callable[[SavedState], None] | None = None,
        base: Params | None = None,
        updates: int = 0,
    ) -> None:
        # scipy and the optimiser, imported while the pipeline is built (start-up), never at a tick
        from tiltcan.supervision import update

        self._update = update
        self.settings = settings
        self.recorder = Recorder(settings.window_s + settings.interval_s + 1.0)
        self.params = dict(params)
        self.base = dict(base if base is not None else params)
        self._apply = apply
        self._on_update = on_update
        self.candidates: dict[str, Params] = {}
        self.updates = updates
        self.cost = math.nan  # eq. 29 of Algorithm 3 (or the model) on the latest fresh data, deg/s
        self.costs: dict[str, float] = {}
        self.windows = self.rejected = self.failures = 0
        self.slices = 0  # slices run since start (each one tick's share of an update)
        self.last: Outcome | None = None
        self.late = 0  # results finished after their apply point
        self.bank: EstimatorBank | None = None  # published into (SupervisionCost, SupervisionUpdates)
        self._next: float | None = None
        self._prev_end = -math.inf
        self._drop()

    def _drop(self) -> None:
        self._steps: UpdateSteps | None = None  # the update in progress
        self._request: tuple[Any, np.ndarray] | None = None  # its cost and the points it asked for
        self._costs = np.empty(0)
        self._row = 0
        self._rows = 1  # rows per slice for this window
        self._result: Outcome | None = None  # finished, waiting for its apply point
        self._apply_at = math.inf

    def reset(self, params: Params) -> None:
        """New configured parameters (SIGHUP with a changed params file): start over from them."""
        self.params = dict(params)
        self.base = dict(params)
        self.candidates = {}
        self._drop()  # an update still in progress is for the old set: dropped
        self._prev_end = -math.inf

    @property
    def busy(self) -> bool:
        """An update is in progress (its slices are still running)."""
        return self._steps is not None


    def on_tick(self, now: float) -> None:
        """After a tick's frames: apply a finished result, take a window, or run one slice."""
        s = self.settings
        if self._next is None:
            self._next = now + s.window_s
        if self._result is not None:
            if now >= self._apply_at:
                self._collect(self._result)
            return
        if self._steps is not None:
            self._slice(now)
            return
        if now >= self._next:
            while self._next <= now:
                self._next += s.interval_s
            window = self.recorder.snapshot(now - s.window_s, now)
            job = self._update.Job(window, self._prev_end, dict(self.params), dict(self.candidates), s)
            self._prev_end = now
            self._apply_at = now + s.apply_after_s
            self.windows += 1
            self._steps = self._update.steps(job)
            self._row = -1  # not started: its first slice runs it to its first request
            self._rows = max(1, s.slice_samples // max(1, window.samples))

    def _slice(self, now: float) -> None:
        """One tick's share of the update: a few cost rows, or the optimiser's next step."""
        self.slices += 1
        try:
            if self._request is not None:
                cost, points = self._request
                i, j = self._row, min(self._row + self._rows, len(points))
                self._costs[i:j] = cost(points[i:j])
                self._row = j
                if j >= len(points):
                    self._request = None
                return
            try:
                steps = self._steps
                cost, points = next(steps) if self._row < 0 else steps.send(self._costs)
            except StopIteration as stop:
                self._steps = None
                self._result = stop.value
                if now >= self._apply_at:
                    self.late += 1
                return
            self._request = (cost, points) if len(points) else None
            self._costs = np.empty(len(points))
            self._row = 0
        except Exception as exc:  # a failed fit must not stop the outputs: logged, counted, last good set kept
            self.failures += 1
            self.candidates = {}
            self._drop()
            log.warning("supervision update failed, keeping the last good parameters: %r", exc)

    def _collect(self, out: Outcome) -> None:
        self._result = None
        self._apply_at = math.inf
        self.last = out
        self.candidates = out.candidates
        self.costs = {name: g.cost for name, g in out.groups.items()}
        self.cost = self.costs.get("alg3", self.costs.get("model", math.nan))
        if self.bank is not None:
            self.bank.supervision_cost = self.cost
        self.rejected += sum(g.verdict.startswith("rejected") for g in out.groups.values())
        if out.accepted:
            self.params = dict(out.params)
            self.updates += 1
            self._apply(self.params)  # also publishes the update count
            if self._on_update is not None:
                self._on_update(SavedState(dict(self.params), dict(self.base), self.updates, self.cost))

    def close(self) -> None:
        self._drop()


@dataclass
class SupervisionIO:
    """What the driver (``run``, ``process``) gives the pipeline for supervision: the state
    file's contents at start, and who persists an accepted set."""

    saved: SavedState | None = None
    on_update: Callable[[SavedState], None] | None = None


def _attach(settings: Settings, bank: EstimatorBank, io: SupervisionIO, start: Params | None = None,
            updates: int = 0) -> Supervisor:
    base = params_of(settings.estimation)
    params = dict(start if start is not None else base)

    def apply(p: Params) -> None:
        bank.reload(with_params(bank.settings, p))
        bank.supervision_updates = sup.updates
        bank.supervision_cost = sup.cost

    sup = Supervisor(settings.supervision, params, apply, io.on_update, base, updates)
    sup.bank = bank
    bank.recorder = sup.recorder
    bank.supervision_updates = updates
    if params != base:
        bank.reload(with_params(bank.settings, params))
    return sup


def build(settings: Settings, bank: EstimatorBank, io: SupervisionIO | None) -> Supervisor | None:
    """The supervisor for ``settings`` (None when disabled), resuming a saved set whose
    base is the configured one (a changed params file wins over the state file)."""
    if not settings.supervision.enabled:
        return None
    io = io or SupervisionIO()
    saved = io.saved
    if saved is not None and saved.base == params_of(settings.estimation):
        log.info("supervision resumes the saved parameters (%d updates)", saved.updates)
        return _attach(settings, bank, io, saved.params, saved.updates)
    if saved is not None:
        log.info("supervision: the params file changed since the state was saved; starting from the params file")
    return _attach(settings, bank, io)


def reconcile(sup: Supervisor | None, old: Settings, new: Settings, bank: EstimatorBank,
              io: SupervisionIO | None) -> tuple[Supervisor | None, EstimationSettings]:
    """After a reload: the supervisor to keep and the estimation settings the bank runs.

    Changed parameters in the files take effect (supervision restarts from them);
    otherwise the supervised set is kept."""
    changed = params_of(new.estimation) != params_of(old.estimation)
    if not new.supervision.enabled:
        if sup is not None:
            sup.close()
            bank.recorder = None
            bank.supervision_cost = math.nan  # SNA again: no supervision, no cost
            bank.supervision_updates = 0
        return None, new.estimation
    if sup is None:
        sup = _attach(new, bank, io or SupervisionIO())
        return sup, new.estimation
    sup.settings = new.supervision
    sup.recorder.keep_s = new.supervision.window_s + new.supervision.interval_s + 1.0
    if changed:
        sup.reset(params_of(new.estimation))
        return sup, new.estimation
    return sup, with_params(new.estimation, sup.params)
