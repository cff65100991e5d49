"""``tiltcan process LOG [LOG ...] -o OUT``: run the pipeline over recorded logs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from typing import TYPE_CHECKING

from tiltcan.cli.common import add_settings_options, settings_from_args

if TYPE_CHECKING:  # the CLI imports every subcommand to build its parser: keep that cheap
    from rich.console import Console

    from tiltcan.fleet.jobs import LogResult
    from tiltcan.supervision.supervisor import SupervisionIO
    from tiltcan.logs import ProcessReport


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "process",
        help="run the estimators over recorded CAN logs",
        description=(
            "Run the pipeline over recorded logs (candump -L .log, .asc, .blf, .csv, .trc), "
            "driven by each log's timestamps, and write the output frames to OUT "
            "(format by extension, timestamps in the input's time base). With several logs, "
            "OUT is a folder and each output keeps its input's file name. Paths may be fsspec "
            "URLs (s3://...) where the filesystem package is installed."
        ),
    )
    parser.add_argument("input", nargs="+", metavar="LOG", help="input CAN log(s)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="output CAN log (one input) or folder (several)")
    parser.add_argument("--engine", choices=("batch", "stream"), default="batch",
                        help="batch: whole logs as arrays (default); stream: frame by frame, as 'run' does. "
                             "Same output bytes")
    parser.add_argument("--chunk-frames", type=int, metavar="N",
                        help="batch engine: read, run and write the log N frames at a time (memory bounded "
                             "whatever its length; same output bytes). Default: logs over ~1,000,000 frames "
                             "run in chunks of 65536")
    parser.add_argument("-j", "--jobs", type=int, metavar="N", help="logs processed in parallel (default: cores)")
    parser.add_argument("--dask", metavar="ADDRESS", help="run the logs on a Dask cluster (scheduler address, "
                        "or 'local' for a LocalCluster of --jobs workers); needs the fleet extra")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    parser.add_argument("-q", "--quiet", action="store_true", help="no summary or progress on stderr")
    parser.add_argument(
        "--state", type=Path, metavar="FILE",
        help="live supervision's state file (one log only): resumed at the start of the log, rewritten after "
             "each accepted update",
    )
    add_settings_options(parser)
    parser.set_defaults(func=_do_process, ends_startup=True)  # after the engine's imports (tiltcan.cli.end_startup)


def print_report(report: "ProcessReport", console: "Console") -> None:
    from rich.table import Table

    span = (report.last_time - report.first_time) if report.first_time is not None else 0.0
    table = Table(title=f"{report.frames_in} frames in ({span:.2f} s), {report.frames_out} frames out", title_justify="left")
    table.add_column("counter")
    table.add_column("value", justify="right")
    for key, value in report.counters.items():
        table.add_row(key, str(value))
    console.print(table)
    if report.reasons:
        rejected = Table(title="rejected frames by reason", title_justify="left")
        rejected.add_column("reason")
        rejected.add_column("frames", justify="right")
        for reason, n in report.reasons.items():
            rejected.add_row(reason, str(n))
        console.print(rejected)


def _same_file(a: str, b: str) -> bool:
    from tiltcan.fleet.remote import is_url

    if is_url(a) or is_url(b):
        return a == b
    return Path(a).resolve() == Path(b).resolve()


# The batch engine is one thread per log (and --jobs runs one process per log): OpenBLAS's
# thread pool, started when numpy is imported, is never used here and costs ~40 ms of CPU
# per process on a 2-core VM. Set before numpy is first imported; a user's own value wins.
_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "1")


def _do_process(args: argparse.Namespace) -> int:
    import os

    os.environ.setdefault(*_BLAS_THREADS)
    from tiltcan.errors import ConfigError, LogFormatError
    from tiltcan.offline.heap import keep_freed_memory

    keep_freed_memory()  # this process and the workers it forks

    settings = settings_from_args(args)
    inputs = [str(p) for p in args.input]
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs {args.jobs}: must be at least 1")
    if args.chunk_frames is not None and args.chunk_frames < 1:
        raise ConfigError(f"--chunk-frames {args.chunk_frames}: must be at least 1")
    from tiltcan.fleet.remote import is_url

    many = len(inputs) > 1 or (not is_url(args.output) and Path(args.output).is_dir())
    if args.state is not None:  # checked before OUT is created: a refused command leaves nothing behind
        if many:
            raise ConfigError("--state: give one input log and one output file (a state file follows one "
                              "vehicle's log)")
        for flag, given in (("--dask", args.dask is not None), ("--json", args.json)):
            if given:
                raise ConfigError(f"--state: not with {flag} (the state file is resumed and rewritten by a "
                                  "single-log run in this process)")
        if not settings.supervision.enabled:
            raise ConfigError("--state: live supervision is off (supervision.enabled = false): nothing would "
                              "resume or update the state file; --set supervision.enabled=true or drop --state")
    if not many and args.dask is None and not args.json:
        return _single(inputs[0], args, settings)
    if args.chunk_frames is not None:
        raise ConfigError("--chunk-frames: one input log only (with several, each log over ~1,000,000 frames "
                          "runs in chunks of 65536 by itself)")
    from tiltcan.fleet.jobs import output_paths

    if many and not is_url(args.output):
        out = Path(args.output)
        if out.exists() and not out.is_dir():
            raise LogFormatError(f"output {out}: several input logs need OUT to be a folder")
        if not out.parent.is_dir():
            raise LogFormatError(f"output {out}: folder {out.parent} does not exist")
        out.mkdir(exist_ok=True)
    outputs = output_paths(inputs, args.output, many)
    for src, dst in zip(inputs, outputs):
        if _same_file(src, dst):
            raise LogFormatError(f"output log {dst}: is the input log {src}; choose another folder")
    return _many(list(zip(inputs, outputs)), args, settings)


def _supervision_io(state: Path | None) -> "SupervisionIO | None":
    """The state file's hooks for live supervision, or None without ``--state``."""
    if state is None:
        return None
    from tiltcan.supervision.state import check_writable, load_state, writer
    from tiltcan.supervision.supervisor import SupervisionIO

    check_writable(state)
    return SupervisionIO(saved=load_state(state), on_update=writer(state))


def _single(source: str, args: argparse.Namespace, settings) -> int:  # type: ignore[no-untyped-def]
    from tiltcan.errors import LogFormatError

    if _same_file(source, args.output):
        raise LogFormatError(f"output log {args.output}: is the input log; choose another file")
    from tiltcan.cli import end_startup
    from tiltcan.fleet.remote import local_copy, published
    from tiltcan.offline.engine import batch_models

    if args.engine == "stream" or args.state is not None or not batch_models(settings):
        from tiltcan.cli.progress import bar
        from tiltcan.logs import process_log

        end_startup()
        with local_copy(source) as src, published(args.output) as dst, \
                bar(f"processing {Path(source).name} (frames)", quiet=args.quiet) as advance:
            report = process_log(src, dst, settings, _supervision_io(args.state), progress=advance)
    else:
        from tiltcan.cli.progress import bar
        from tiltcan.offline.engine import STAGES, process_log_batch

        end_startup()  # the engine's modules are imported: frozen out of the collector's way
        with local_copy(source) as src, published(args.output) as dst, \
                bar(f"processing {Path(source).name} (stages)", total=STAGES, quiet=args.quiet) as advance:
            report = process_log_batch(src, dst, settings, progress=advance, chunk_frames=args.chunk_frames)
    if not args.quiet:
        from rich.console import Console

        print_report(report, Console(file=sys.stderr))
    return 0


def _many(jobs: list[tuple[str, str]], args: argparse.Namespace, settings) -> int:  # type: ignore[no-untyped-def]
    import json
    import time

    from tiltcan.cli import end_startup
    from tiltcan.cli.progress import bar
    from tiltcan.fleet.jobs import default_jobs, failed, run_local

    end_startup()
    workers = args.jobs or default_jobs()
    t0 = time.perf_counter()
    with bar("processing logs", total=len(jobs), quiet=args.quiet) as advance:
        def done(result: "LogResult") -> None:
            advance(1, description=None if result.ok else f"processing logs ({result.input} failed)")

        if args.dask:
            from tiltcan.fleet.dask_jobs import run_dask

            results = run_dask(jobs, settings, args.engine, args.dask, workers, done)
        else:
            results = run_local(jobs, settings, args.engine, workers, done)
    wall = time.perf_counter() - t0
    from tiltcan.fleet.summary import summary_json, summary_table

    if args.json:
        json.dump(summary_json(results, wall), sys.stdout, indent=2)
        print()
    if not args.quiet:
        from rich.console import Console

        console = Console(file=sys.stderr)
        console.print(summary_table(results, wall))
    bad = failed(results)
    if bad and not args.quiet:
        for r in bad:
            print(f"tiltcan process: {r.input}: skipped: {r.error}", file=sys.stderr)
    return 1 if bad else 0
