"""``tiltcan evaluate OUT --truth FILE | --inputs IN``: score output frames against a reference."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI imports every subcommand to build its parser: keep that cheap
    from rich.table import Table

    from tiltcan.evaluation import Score


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="score tiltcan's output log against the true tilt",
        description=(
            "Decode tiltcan's output frames (E2E checked, SNA as gaps) and report each angle "
            "signal's error against the simulator's truth sidecar or a rig's PotAngle."
        ),
    )
    parser.add_argument("output", type=Path, nargs="+", metavar="OUT",
                        help="log(s) of tiltcan's output frames; with several, --truth/--inputs may be a "
                             "folder matched by file name (see tiltcan.fleet.evaluate)")
    ref = parser.add_mutually_exclusive_group(required=True)
    ref.add_argument("--truth", type=Path, metavar="FILE", help="truth sidecar written by 'tiltcan simulate' (*.truth.npz)")
    ref.add_argument("--inputs", type=Path, metavar="IN", help="input log whose PotAngle is the reference")
    parser.add_argument("--settle", type=float, default=1.0, metavar="S", help="seconds ignored at the start (default 1)")
    parser.add_argument("--json", action="store_true", help="print the scores as JSON on stdout")
    parser.add_argument("--report", type=Path, metavar="DIR",
                        help="with several OUT: folder for the CSV (and Parquet) tables (default: OUT's folder/evaluation)")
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
    if len(args.output) > 1 or args.report is not None:
        from tiltcan.fleet.evaluate import run

        report = args.report or args.output[0].parent / "evaluation"
        return run(args.output, args.truth, args.inputs, args.settle, report, args.json)
    args.output = args.output[0]
    from rich.console import Console

    from tiltcan.evaluation import decode_outputs, load_truth, pot_reference, score
    from tiltcan.logs import read_frames

    reference = load_truth(args.truth) if args.truth else pot_reference(read_frames(args.inputs))
    series, bad = decode_outputs(read_frames(args.output))
    scores = score(series, reference, settle_s=args.settle)
    if args.json:
        json.dump({"e2e_failures": bad, "scores": [s.__dict__ for s in scores]}, sys.stdout, indent=2)
        print()
    else:
        console = Console()
        console.print(scores_table(scores, f"{args.output}: error against {args.truth or args.inputs}"))
        if bad:
            console.print(f"[red]{bad} output frames failed E2E or could not be decoded[/red]")
    return 0 if not bad else 1
