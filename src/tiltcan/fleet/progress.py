"""A rich progress bar over logs, on stderr only when it is a terminal."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tiltcan.fleet.jobs import LogResult


@contextlib.contextmanager
def progress_for(total: int, quiet: bool = False) -> Iterator[Callable[["LogResult"], None]]:
    """Yields ``advance(result)``; silent when quiet or stderr is not a TTY."""
    if quiet or not sys.stderr.isatty():
        yield lambda result: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("processing"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.description}"), console=Console(file=sys.stderr), transient=True) as bar:
        task = bar.add_task("", total=total)

        def advance(result: "LogResult") -> None:
            bar.update(task, advance=1, description=("" if result.ok else f"[red]failed: {result.input}[/red]"))

        yield advance
