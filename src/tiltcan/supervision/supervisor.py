"""The pipeline's side of live supervision: when to take a window, when to apply a result.

No threads and no clocks here: :meth:`Supervisor.on_tick` is called by the pipeline at
each output tick with the pipeline's time. Every ``interval_s`` (the first once a
whole window exists) it snapshots the last ``window_s`` and hands an
:class:`~tiltcan.supervision.update.Job` to an executor. The result is applied at a
deterministic point: the first tick at or after the snapshot's time + ``apply_after_s``.

- ``tiltcan process`` uses :class:`InlineExecutor`: the job is computed at the tick that
  took the snapshot and held until its apply point.
- ``tiltcan run`` uses a worker process (:func:`worker_executor`, lowest CPU priority; no
  shared GIL, so the fixed-rate loop is never held up by a fit). A result the worker
  finishes before its apply point (a fit takes ~0.2-0.5 s of CPU here, paced to a
  quarter of a CPU; the default delay is 2 s) is applied at exactly the same tick as
  in ``process``, so both give the same outputs for the same frames. One finished later is applied at the first tick after
  it is ready, and counted in ``late``.
"""

from __future__ import annotations

import logging
import math
from concurrent.futures import Future
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol

from tiltcan.supervision.params import Params, params_of, with_params
from tiltcan.supervision.settings import SupervisionSettings
from tiltcan.supervision.state import SavedState
from tiltcan.supervision.window import Recorder

if TYPE_CHECKING:
    from tiltcan.config import Settings
    from tiltcan.supervision.update import Outcome
    from tiltcan.estimation import EstimatorBank
    from tiltcan.estimation.settings import EstimationSettings

log = logging.getLogger(__name__)


class Executor(Protocol):
    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Future: ...

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None: ...


class InlineExecutor:
    """Runs the job at once in the caller (deterministic: ``tiltcan process``, tests)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Future:
        f: Future = Future()
        try:
            f.set_result(fn(*args))
        except Exception as exc:  # handed to the caller through the future, as a pool would
            f.set_exception(exc)
        return f

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        return None


def worker_executor() -> Executor:
    """One worker process (spawned, not forked: the daemon's state stays its own) at nice 19."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from tiltcan.supervision.worker import lowest_priority

    return ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=lowest_priority)


class Supervisor:
    """Owns the window recorder (attached to the bank), the last good set and the pending candidates."""

    def __init__(
        self,
        settings: SupervisionSettings,
        params: Params,
        apply: Callable[[Params], None],
        executor: Executor | None = None,
        on_update: Callable[[SavedState], None] | None = None,
        base: Params | None = None,
        updates: int = 0,
    ) -> None:
        self.settings = settings
        self.recorder = Recorder(settings.window_s + settings.interval_s + 1.0)
        self.params = dict(params)
        self.base = dict(base if base is not None else params)
        self._apply = apply
        self.executor = executor or InlineExecutor()
        self._on_update = on_update
        self.candidates: dict[str, Params] = {}
        self.updates = updates
        self.cost = math.nan  # eq. 29 of Algorithm 3 (or the model) on the latest fresh data, deg/s
        self.costs: dict[str, float] = {}
        self.windows = self.rejected = self.failures = 0
        self.last: Outcome | None = None
        self._future: Future | None = None
        self._apply_at = math.inf
        self.late = 0  # results the worker finished after their apply point
        self._late_counted = False
        self._next: float | None = None
        self._prev_end = -math.inf
        self.bank: EstimatorBank | None = None  # published into (SupervisionCost, SupervisionUpdates)

    def reset(self, params: Params) -> None:
        """New configured parameters (SIGHUP with a changed params file): start over from them."""
        self.params = dict(params)
        self.base = dict(params)
        self.candidates = {}
        self._future = None  # a result still being computed is for the old set: dropped
        self._apply_at = math.inf
        self._prev_end = -math.inf

    def pending(self) -> tuple[Future | None, float]:
        """The job in flight (or None) and the time from which its result is applied."""
        return self._future, self._apply_at

    def on_tick(self, now: float) -> None:
        s = self.settings
        if self._next is None:
            self._next = now + s.window_s
        if now >= self._apply_at:
            self._collect(now)
        if self._future is None and now >= self._next:
            while self._next <= now:
                self._next += s.interval_s
            # imported here: scipy and the optimiser only for a pipeline that supervises
            from tiltcan.supervision.update import Job, compute

            window = self.recorder.snapshot(now - s.window_s, now)
            job = Job(window, self._prev_end, dict(self.params), dict(self.candidates), s)
            self._prev_end = now
            self._apply_at = now + s.apply_after_s
            self._late_counted = False
            self.windows += 1
            try:
                self._future = self.executor.submit(compute, job)
            except Exception as exc:  # e.g. the worker cannot start: the outputs go on, last good set kept
                self.failures += 1
                log.warning("supervision update not started, keeping the last good parameters: %r", exc)
                return
            if s.apply_after_s <= 0.0:
                self._collect(now)

    def _collect(self, now: float) -> None:
        f = self._future
        if f is None:
            return
        if not f.done():
            if not self._late_counted:
                self.late += 1
                self._late_counted = True
            return
        self._future = None
        self._apply_at = math.inf
        try:
            out: Outcome = f.result()
        except Exception as exc:  # a failed fit must not stop the outputs: logged, counted, last good set kept
            self.failures += 1
            self.candidates = {}
            log.warning("supervision update failed, keeping the last good parameters: %r", exc)
            return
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
        self.executor.shutdown(wait=False, cancel_futures=True)


@dataclass
class SupervisionIO:
    """What the driver (``run``, ``process``) gives the pipeline for supervision: where
    jobs run, the state file's contents at start, and who persists an accepted set."""

    executor: Executor | None = None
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

    sup = Supervisor(settings.supervision, params, apply, io.executor, io.on_update, base, updates)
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
