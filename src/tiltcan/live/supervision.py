"""Live supervision in ``tiltcan run``: the state file is written off the loop.

The fits run in the loop's own thread, a slice after each tick's frames are sent
(:class:`tiltcan.supervision.supervisor.Supervisor`). The state file is written by a
single background thread (fsync can take longer than a tick).
"""

from __future__ import annotations

import logging
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from tiltcan.supervision.state import SavedState, load_state, save_state
from tiltcan.supervision.supervisor import SupervisionIO

log = logging.getLogger(__name__)


class StateSaver:
    """Writes the state file from one background thread, newest state last."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tiltcan-state")
        self._thread.submit(int).result()  # its thread started now, not at the first update's tick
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


def live_io(state_path: Path | None) -> tuple[SupervisionIO, StateSaver | None]:
    """The daemon's supervision hooks: saved state, background saver."""
    saver = StateSaver(state_path) if state_path is not None else None
    saved = load_state(state_path) if state_path is not None else None
    return SupervisionIO(saved, saver), saver
