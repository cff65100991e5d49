"""The log formats by file extension (no python-can here: the batch engine checks names early)."""

from __future__ import annotations

from pathlib import Path

from tiltcan.errors import LogFormatError

READ_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")
WRITE_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")


def checked_suffix(path: Path, allowed: tuple[str, ...], what: str) -> str:
    """``path``'s extension, lower case; LogFormatError naming the file if not ``allowed``."""
    suffix = path.suffix.lower()
    if suffix not in allowed:
        raise LogFormatError(
            f"{what} {path}: unknown log format '{suffix or '(none)'}' (use one of {', '.join(allowed)})"
        )
    return suffix
