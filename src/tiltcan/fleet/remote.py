"""Local paths or fsspec URLs: a URL is copied to a local temporary file around the job."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

from tiltcan.errors import LogFormatError


def is_url(path: str | Path) -> bool:
    return "://" in str(path)


def _fsspec():
    try:
        import fsspec
    except ImportError as exc:
        raise LogFormatError("URLs need fsspec: pip install 'tiltcan[fleet]'") from exc
    return fsspec


@contextlib.contextmanager
def local_copy(source: str | Path) -> Iterator[Path]:
    """``source`` as a local path (a URL is downloaded to a temporary file with its name)."""
    if not is_url(source):
        yield Path(source)
        return
    import shutil
    import tempfile  # only for URLs: with shutil, ~5 ms of start-up a local run does not pay

    fsspec = _fsspec()
    with tempfile.TemporaryDirectory(prefix="tiltcan-") as tmp:
        local = Path(tmp) / PurePosixPath(str(source)).name
        try:
            with fsspec.open(str(source), "rb") as src, open(local, "wb") as dst:
                shutil.copyfileobj(src, dst)
        except (OSError, ValueError, ImportError) as exc:
            raise LogFormatError(f"input log {source}: cannot fetch: {exc}") from exc
        yield local


@contextlib.contextmanager
def published(target: str | Path) -> Iterator[Path]:
    """A local path to write; for a URL, a temporary file uploaded when the job succeeded."""
    if not is_url(target):
        yield Path(target)
        return
    import shutil
    import tempfile

    fsspec = _fsspec()
    with tempfile.TemporaryDirectory(prefix="tiltcan-") as tmp:
        local = Path(tmp) / PurePosixPath(str(target)).name
        yield local
        try:
            with open(local, "rb") as src, fsspec.open(str(target), "wb") as dst:
                shutil.copyfileobj(src, dst)
        except (OSError, ValueError, ImportError) as exc:
            raise LogFormatError(f"output log {target}: cannot upload: {exc}") from exc
