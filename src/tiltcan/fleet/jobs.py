"""The per-log job, and running many of them in local processes.

:func:`process_one` is the unit of work everywhere (in-process, a process pool,
a Dask worker): one input log to one output log, returning a plain-dict record
that says what happened. A bad log is a record with ``ok=False`` and the
reason, never an exception that stops the others.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from tiltcan.errors import LogFormatError, TiltcanError

if TYPE_CHECKING:
    from tiltcan.config import Settings
    from tiltcan.logs import ProcessReport

ENGINES = ("batch", "stream")


@dataclass
class LogResult:
    """What one job did (JSON-ready)."""

    input: str
    output: str
    ok: bool
    error: str = ""
    engine: str = "batch"
    frames_in: int = 0
    frames_out: int = 0
    span_s: float = 0.0
    seconds: float = 0.0
    counters: dict[str, int] = field(default_factory=dict)
    reasons: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def run_engine(source: Path, target: Path, settings: "Settings", engine: str) -> "ProcessReport":
    if engine == "stream":
        from tiltcan.logs import process_log

        return process_log(source, target, settings)
    from tiltcan.offline.engine import process_log_batch

    return process_log_batch(source, target, settings)


def process_one(source: str, target: str, settings: "Settings", engine: str = "batch") -> LogResult:
    """One log through ``engine``; local paths or fsspec URLs (``s3://...``) on either side."""
    from tiltcan.fleet.remote import local_copy, published

    t0 = time.perf_counter()
    result = LogResult(str(source), str(target), ok=False, engine=engine)
    try:
        with local_copy(source) as src, published(target) as dst:
            report = run_engine(src, dst, settings, engine)
    except TiltcanError as exc:
        result.error = str(exc)
    except OSError as exc:
        result.error = f"{source}: {exc.strerror or exc}"
    except Exception as exc:  # a fault in one log must not stop the others: recorded, named, exit 1
        result.error = f"{source}: internal error {type(exc).__name__}: {exc}"
    else:
        result.ok = True
        result.frames_in, result.frames_out = report.frames_in, report.frames_out
        if report.first_time is not None and report.last_time is not None:
            result.span_s = report.last_time - report.first_time
        result.counters, result.reasons = report.counters, report.reasons
    result.seconds = time.perf_counter() - t0
    return result


def output_paths(inputs: list[str], output: str, many: bool) -> list[str]:
    """Each input's output: OUT itself for one log, OUT/<input's file name> for several."""
    if not many:
        return [output]
    names = [Path(i.rstrip("/")).name for i in inputs]
    seen: dict[str, str] = {}
    for src, name in zip(inputs, names):
        if name in seen:
            raise LogFormatError(f"input logs {seen[name]} and {src} have the same file name {name}; "
                                 "outputs keep their input's name, so process them into different folders")
        seen[name] = src
    sep = "" if output.endswith("/") else "/"
    return [f"{output}{sep}{name}" for name in names]


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_local(jobs: list[tuple[str, str]], settings: "Settings", engine: str, workers: int,
              on_done: Callable[[LogResult], None] | None = None) -> list[LogResult]:
    """Every (input, output) job, ``workers`` at a time in processes (1: in this process);
    results in the jobs' order."""
    results: dict[int, LogResult] = {}
    for i, res in _completed(jobs, settings, engine, workers):
        results[i] = res
        if on_done is not None:
            on_done(res)
    return [results[i] for i in range(len(jobs))]


def _completed(jobs: list[tuple[str, str]], settings: "Settings", engine: str,
               workers: int) -> Iterator[tuple[int, LogResult]]:
    if workers <= 1 or len(jobs) <= 1:
        for i, (src, dst) in enumerate(jobs):
            yield i, process_one(src, dst, settings, engine)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    _preload(engine)  # forked workers inherit the imported engine instead of importing it each

    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else None)
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
        futures = {pool.submit(process_one, src, dst, settings, engine): i for i, (src, dst) in enumerate(jobs)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _preload(engine: str) -> None:
    """What every job needs, done once before the workers fork (they inherit it), and the
    heap frozen so the collector does not copy the inherited pages into each worker."""
    import gc

    if engine == "stream":
        import tiltcan.logs.process  # noqa: F401
    else:
        import tiltcan.estimation.batch  # noqa: F401
        import tiltcan.offline.engine  # noqa: F401
        import tiltcan.offline.writers  # noqa: F401
        from tiltcan.offline import candump, wirevec
        from tiltcan.wire.table import load_table

        candump.preload()
        wirevec.preload()
        load_table()
    gc.freeze()


def failed(results: Iterable[LogResult]) -> list[LogResult]:
    return [r for r in results if not r.ok]
