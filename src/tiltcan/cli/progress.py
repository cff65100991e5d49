"""Progress bars for the commands that can take a while (simulate, process, evaluate, calibrate).

One rule for every command: a bar is drawn on stderr only when stderr is a terminal
and the user did not ask for ``--quiet``. Piped, redirected or under systemd's
journal, nothing is written (no escape codes in logs). Usage::

    from tiltcan.cli.progress import add_quiet_option, bar, track

    add_quiet_option(parser)                      # -q/--quiet, if the command lacks one
    with bar("simulating", total=1.0, quiet=args.quiet) as advance:
        simulate(..., progress=lambda f: advance(completed=f))
    for frame in track(frames, "processing", quiet=args.quiet):
        ...

``advance(n)`` adds ``n`` to the done amount; ``advance(completed=x)`` sets it.
With ``total=None`` the bar counts without a known end.
"""

from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager
from typing import IO, Callable, Iterable, Iterator, Protocol, TypeVar

T = TypeVar("T")


class Advance(Protocol):
    def __call__(self, advance: float = 0.0, *, completed: float | None = None,
                 description: str | None = None) -> None: ...


def add_quiet_option(parser: argparse.ArgumentParser) -> None:
    """``-q/--quiet``: no progress bar (and whatever else the command keeps quiet)."""
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")


def enabled(quiet: bool = False, stream: IO[str] | None = None) -> bool:
    """True when a bar would be drawn: ``stream`` (default stderr) is a TTY and not ``quiet``."""
    if quiet:
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or not a real file
        return False


def _nothing(advance: float = 0.0, *, completed: float | None = None, description: str | None = None) -> None:
    return None


@contextmanager
def bar(description: str, total: float | None = None, *, quiet: bool = False,
        stream: IO[str] | None = None) -> Iterator[Advance]:
    """A bar for one piece of work; yields ``advance``. A no-op when not :func:`enabled`."""
    if not enabled(quiet, stream):
        yield _nothing
        return
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TaskProgressColumn,
                               TextColumn, TimeElapsedColumn, TimeRemainingColumn)

    console = Console(file=sys.stderr if stream is None else stream)
    columns = [SpinnerColumn(), TextColumn("[progress.description]{task.description}"), BarColumn()]
    if total is None:
        columns += [MofNCompleteColumn(), TimeElapsedColumn()]
    else:
        columns += [TaskProgressColumn(), TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*columns, console=console, transient=True) as progress:
        task = progress.add_task(description, total=total)

        def advance(advance: float = 0.0, *, completed: float | None = None,
                    description: str | None = None) -> None:
            if completed is not None:
                progress.update(task, completed=completed, description=description)
            else:
                progress.update(task, advance=advance, description=description)

        yield advance
        progress.update(task, completed=total if total is not None else progress.tasks[0].completed)


def track(items: Iterable[T], description: str, total: float | None = None, *, quiet: bool = False,
          stream: IO[str] | None = None, every: int = 1) -> Iterator[T]:
    """Yield ``items`` unchanged, advancing a bar (by ``every`` at a time, to keep it cheap)."""
    if not enabled(quiet, stream):
        yield from items
        return
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with bar(description, total, quiet=quiet, stream=stream) as advance:
        n = 0
        for item in items:
            yield item
            n += 1
            if n == every:
                advance(n)
                n = 0
        if n:
            advance(n)


def fraction_callback(advance: Advance) -> Callable[[float], None]:
    """For APIs that report a completed fraction 0..1 (``simulate(progress=...)``)."""
    return lambda fraction: advance(completed=fraction)
