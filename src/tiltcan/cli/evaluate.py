"""``tiltcan evaluate LOG [--truth FILE | --inputs IN] [--plot DIR]``: score output frames against a reference.

LOG is tiltcan's output log, or an input log that is run through the pipeline first
(its truth sidecar found beside it): :mod:`tiltcan.evaluation.sources`. Figures: :mod:`tiltcan.evaluation.plots`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from typing import TYPE_CHECKING

from tiltcan.cli.common import add_settings_options, settings_from_args

if TYPE_CHECKING:  # the CLI imports every subcommand to build its parser: keep that cheap
    from rich.table import Table

    from tiltcan.evaluation import Score


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="score tiltcan's output log against the true tilt",
        description=(
            "Decode tiltcan's output frames (E2E checked, SNA as gaps) and report each angle "
            "signal's error against the simulator's truth sidecar or a rig's PotAngle. Given an "
            "input log (e.g. sim.log), the pipeline runs over it first and LOG.truth.npz beside "
            "it is the reference."
        ),
    )
    parser.add_argument("output", type=Path, nargs="+", metavar="LOG",
                        help="log(s) of tiltcan's output frames, or an input log to process first; with "
                             "several, --truth/--inputs may be a folder matched by file name (tiltcan.fleet.evaluate)")
    ref = parser.add_mutually_exclusive_group()
    ref.add_argument("--truth", type=Path, metavar="FILE", help="truth sidecar written by 'tiltcan simulate' (*.truth.npz)")
    ref.add_argument("--inputs", type=Path, metavar="IN", help="input log whose PotAngle is the reference")
    parser.add_argument("--settle", type=float, default=1.0, metavar="S", help="seconds ignored at the start (default 1)")
    parser.add_argument("--json", action="store_true", help="print the scores as JSON on stdout")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="write figures (PNG) into DIR (needs matplotlib)")
    parser.add_argument("--svg", action="store_true", help="with --plot: SVG beside each PNG")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--report", type=Path, metavar="DIR",
                        help="with several LOG: folder for the CSV (and Parquet) tables (default: LOG's folder/evaluation)")
    add_settings_options(parser)
    parser.set_defaults(func=_do_evaluate)


def scores_table(scores: "list[Score]", title: str) -> "Table":
    from rich.table import Table

    table = Table(title=title, title_justify="left")
    for col in ("signal", "RMS error, deg", "max |error|, deg", "mean error, deg", "coverage"):
        table.add_column(col, justify="left" if col == "signal" else "right")
    for s in scores:
        table.add_row(s.signal, f"{s.rms:.3f}", f"{s.max_abs:.3f}", f"{s.mean:+.3f}", f"{100 * s.coverage:.0f} %")
    return table


def _do_evaluate(args: argparse.Namespace) -> int:
    if args.svg and args.plot is None:
        from tiltcan.errors import ConfigError

        raise ConfigError("--svg: SVG figures are written beside the PNGs of --plot DIR; give --plot DIR")
    if len(args.output) > 1 or args.report is not None:
        from tiltcan.errors import ConfigError
        from tiltcan.fleet.evaluate import run

        if args.plot is not None:
            raise ConfigError(f"--plot {args.plot}: figures are drawn for one LOG without --report; evaluate "
                              "each log on its own for its figures (several logs or --report write the tables)")
        report = args.report or args.output[0].parent / "evaluation"
        return run(args.output, args.truth, args.inputs, args.settle, report, args.json, settings_from_args(args))
    args.output = args.output[0]
    from rich.console import Console

    from tiltcan.offline.heap import return_freed_memory

    return_freed_memory()  # a long log's read-back frees many blocks on its way to a few arrays

    from tiltcan.evaluation import sources
    from tiltcan.cli.progress import track
    from tiltcan.evaluation import score

    settings = settings_from_args(args)
    wrap = lambda frames, what: track(frames, what, quiet=args.quiet, every=1024)  # noqa: E731
    ev = sources.load(args.output, settings, args.truth, args.inputs, wrap)
    scores = score(ev.series, ev.reference, settle_s=args.settle)
    bad, processed, reference_name = ev.e2e_failures, ev.processed, ev.reference_name
    figures = []
    if args.plot is not None:
        from tiltcan.evaluation import plots

        figure_set = plots.prepare(ev, scores, settle_s=args.settle, title=args.output.name)
        del ev  # the series, before matplotlib comes in (a 4 h log's are ~250 MB)
        return_freed_memory()
        figures = plots.write(figure_set, args.plot, svg=args.svg)
    if args.json:
        json.dump({"e2e_failures": bad, "scores": [s.__dict__ for s in scores],
                   "figures": [str(f) for f in figures]}, sys.stdout, indent=2)
        print()
    else:
        console = Console()
        what = f"{args.output} (processed here)" if processed else str(args.output)
        console.print(scores_table(scores, f"{what}: error against {reference_name}"))
        for f in figures:
            console.print(f"figure: {f}")
        if bad:
            console.print(f"[red]{bad} output frames failed E2E or could not be decoded[/red]")
    return 0 if not bad else 1
