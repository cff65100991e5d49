"""``tiltcan process IN -o OUT``: run the pipeline over a recorded log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from typing import TYPE_CHECKING

from tiltcan.cli.common import add_settings_options, settings_from_args

if TYPE_CHECKING:  # the CLI imports every subcommand to build its parser: keep that cheap
    from rich.console import Console

    from tiltcan.logs import ProcessReport


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "process",
        help="run the estimators over a recorded CAN log",
        description=(
            "Run the pipeline over a recorded log (candump -L .log, .asc, .blf, .csv, .trc), "
            "driven by the log's timestamps, and write the output frames to OUT "
            "(format by extension, timestamps in the input's time base)."
        ),
    )
    parser.add_argument("input", type=Path, metavar="IN", help="input CAN log")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="output CAN log")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary on stderr")
    parser.add_argument(
        "--state", type=Path, metavar="FILE",
        help="live supervision's state file: resumed at the start of the log, rewritten after each accepted update",
    )
    add_settings_options(parser)
    parser.set_defaults(func=_do_process)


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


def _do_process(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    if args.input.resolve() == args.output.resolve():
        from tiltcan.errors import LogFormatError

        raise LogFormatError(f"output log {args.output}: is the input log; choose another file")
    from rich.console import Console

    from tiltcan.cli.progress import bar
    from tiltcan.logs import process_log

    supervision = None
    if args.state is not None:
        from tiltcan.supervision.state import check_writable, load_state, writer
        from tiltcan.supervision.supervisor import SupervisionIO

        check_writable(args.state)
        supervision = SupervisionIO(saved=load_state(args.state), on_update=writer(args.state))
    with bar(f"processing {args.input.name} (frames)", quiet=args.quiet) as advance:
        report = process_log(args.input, args.output, settings, supervision, progress=advance)
    if not args.quiet:
        print_report(report, Console(file=sys.stderr))
    return 0
