"""Live supervision in ``tiltcan run``: fits off the loop, state saved off the loop.

The fit runs in one worker process at nice 19 (:func:`tiltcan.supervision.supervisor.
worker_executor`), started at the first update: a thread would share the GIL with
the fixed-rate loop and could hold a tick up for a whole switch interval (5 ms). The
state file is written by a single background thread (fsync can take longer than a tick).
"""

from __future__ import annotations

import logging
import os
import threading
from concurrent.futures import BrokenExecutor, Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

from tiltcan.supervision.state import SavedState, load_state, save_state
from tiltcan.supervision.supervisor import Executor, SupervisionIO, worker_executor
from tiltcan.supervision.worker import MALLOC_ENV, make_idle

log = logging.getLogger(__name__)


class LazyWorker:
    """The worker process, created on the first job and again if it died."""

    def __init__(self, factory: Callable[[], Executor] = worker_executor) -> None:
        self._factory = factory
        self._pool: Executor | None = None

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Future:
        if self._pool is None:
            self._pool = self._factory()
        try:
            return self._pool.submit(fn, *args)
        except BrokenExecutor:
            log.warning("supervision worker died; starting a new one")
            self._pool = self._factory()
            return self._pool.submit(fn, *args)

    def start(self) -> None:
        """Start the worker now (the daemon's start-up), not at the first update's tick.

        Spawned from a short-lived thread in SCHED_IDLE (nice 19 if refused): Linux threads
        have their own scheduling class and a child inherits its forking thread's, so the
        worker is at the lowest priority from its first instruction (its start-up imports
        included), and so are the pool's helper threads, which only move jobs and results.
        Its malloc keeps freed memory (``MALLOC_ENV``)."""
        from tiltcan.supervision.worker import warm_up

        if self._pool is not None:
            return

        def spawn() -> None:
            make_idle(threading.get_native_id())
            self.submit(warm_up)

        saved = {k: os.environ.get(k) for k in MALLOC_ENV}
        os.environ.update(MALLOC_ENV)  # inherited by the worker at its exec (spawn), then restored

        try:
            thread = threading.Thread(target=spawn, name="tiltcan-worker-start")
            thread.start()
            thread.join()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)
            self._pool = None


class StateSaver:
    """Writes the state file from one background thread, newest state last."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tiltcan-state")
        self.saved = 0

    def __call__(self, state: SavedState) -> None:
        self._thread.submit(self._save, state)

    def _save(self, state: SavedState) -> None:
        try:
            save_state(self.path, state)
            self.saved += 1
        except OSError as exc:
            log.error("supervision state file %s: cannot write (%s); the parameters stay in use", self.path, exc)

    def close(self) -> None:
        self._thread.shutdown(wait=True)


def live_io(state_path: Path | None, executor: Executor | None = None) -> tuple[SupervisionIO, StateSaver | None]:
    """The daemon's supervision hooks: worker process, saved state, background saver."""
    saver = StateSaver(state_path) if state_path is not None else None
    saved = load_state(state_path) if state_path is not None else None
    return SupervisionIO(executor or LazyWorker(), saved, saver), saver
