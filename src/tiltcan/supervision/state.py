"""The supervision state file: the last good parameter set, so a restart resumes it.

JSON, written atomically (a temporary file in the same directory, fsync, rename), so a
crash mid-write leaves the old file. A file that cannot be read or does not hold a
complete set is ignored with one warning line and moved aside to ``FILE.corrupt`` (nothing
is lost): supervision then starts from the configured parameters, and the next accepted
update writes a new file.
"""

from __future__ import annotations

import json
import logging
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from tiltcan.errors import TiltcanError

from tiltcan.supervision.settings import ALG3_PARAMS, MODEL_PARAMS

log = logging.getLogger(__name__)
VERSION = 1
_NAMES = (*ALG3_PARAMS, *MODEL_PARAMS)


@dataclass(frozen=True)
class SavedState:
    """``params``: the last good set; ``base``: the configured set it grew from (a changed
    params file wins over the saved set); ``updates``: accepted updates; ``cost``: eq. 29, deg/s."""

    params: dict[str, float]
    base: dict[str, float]
    updates: int = 0
    cost: float = math.nan

    def to_json(self) -> str:
        doc = {"version": VERSION, "params": self.params, "base": self.base, "updates": self.updates,
               "cost": self.cost if math.isfinite(self.cost) else None}
        return json.dumps(doc, indent=1, sort_keys=True) + "\n"


def _params(doc: object, key: str) -> dict[str, float]:
    if not isinstance(doc, dict) or not isinstance(doc.get(key), dict):
        raise ValueError(f"no '{key}' table")
    table = doc[key]
    out = {}
    for name in _NAMES:
        v = table.get(name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"'{key}.{name}' missing or not a finite number")
        out[name] = float(v)
    return out


def check_writable(path: Path | str) -> Path:
    """The state file's directory must exist (checked at start, not at the first update)."""
    path = Path(path)
    if path.is_dir():
        raise TiltcanError(f"supervision state file {path}: is a directory")
    if not path.parent.is_dir():
        raise TiltcanError(f"supervision state file {path}: directory {path.parent} does not exist")
    return path


def load_state(path: Path | str) -> SavedState | None:
    """The saved state, or None (absent: silently; unreadable or corrupt: one warning)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        log.warning("supervision state file %s: unreadable (%s); starting from the configured parameters", path, exc)
        return None
    try:
        doc = json.loads(text)
        if not isinstance(doc, dict) or doc.get("version") != VERSION:
            raise ValueError(f"not a version {VERSION} state file")
        updates = doc.get("updates", 0)
        if isinstance(updates, bool) or not isinstance(updates, int) or updates < 0:
            raise ValueError("'updates' is not a count")
        cost = doc.get("cost")
        cost = float(cost) if isinstance(cost, (int, float)) and not isinstance(cost, bool) else math.nan
        return SavedState(_params(doc, "params"), _params(doc, "base"), updates, cost)
    except ValueError as exc:  # json.JSONDecodeError is a ValueError
        aside = _move_aside(path)
        log.warning("supervision state file %s: ignored, corrupt (%s)%s; starting from the configured parameters",
                    path, str(exc).splitlines()[0], f", kept as {aside}" if aside else "")
        return None


def _move_aside(path: Path) -> Path | None:
    """The corrupt file renamed to FILE.corrupt, so the next save cannot overwrite it."""
    aside = path.with_name(path.name + ".corrupt")
    try:
        os.replace(path, aside)
    except OSError:
        return None
    return aside


def save_state(path: Path | str, state: SavedState) -> None:
    """Write ``state`` atomically (raises OSError)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(state.to_json())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # the rename itself must survive a power cut
        dfd = os.open(path.parent, os.O_DIRECTORY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def writer(path: Path | str) -> Callable[[SavedState], None]:
    """A synchronous saver for ``tiltcan process``: a write failure is one clear error."""
    path = Path(path)

    def save(state: SavedState) -> None:
        try:
            save_state(path, state)
        except OSError as exc:
            raise TiltcanError(f"supervision state file {path}: cannot write: {exc.strerror or exc}") from exc

    return save
