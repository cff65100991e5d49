"""``tiltcan demo``: a simulated rig on a running scooter, through the real pipeline.

No hardware and no root: simulate -> CAN log -> ``tiltcan process`` -> score against
the physics' truth, and show the frames as candump and cantools would.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tiltcan.cli.common import add_settings_options, settings_from_args
from tiltcan.cli.evaluate import scores_table


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="simulate a rig, run tiltcan over it and score every estimator",
        description="Simulate, process and score, with no hardware: the quickest look at tiltcan.",
    )
    parser.add_argument("--scenario", default="rider-lean", help="simulator scenario (tiltcan simulate --list)")
    parser.add_argument("--vibration", default="ride", help="vibration level: none, idle, ride")
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds (default 20)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    parser.add_argument("-o", "--output-dir", type=Path, default=Path("tiltcan-demo"), metavar="DIR",
                        help="where the logs and the plot go (default ./tiltcan-demo)")
    parser.add_argument("--no-plot", action="store_true", help="do not draw demo.png")
    add_settings_options(parser)
    parser.set_defaults(func=_do_demo)


def _candump_line(msg) -> str:
    return f"({msg.timestamp:.6f}) vcan0 {msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()}"


def _cantools_text(codec, msg) -> str:
    """One frame as ``python -m cantools decode --single-line`` shows it."""
    import numpy as np

    message = codec.message_by_id(msg.arbitration_id)
    values = message.decode(bytes(msg.data))
    parts = []
    for sig in message.signals:
        v = values[sig.name]
        text = f"{v:.{max(0, -int(np.floor(np.log10(sig.scale))))}f}" if isinstance(v, float) else str(v)
        parts.append(f"{sig.name}: {text}" + (f" {sig.unit}" if sig.unit and not isinstance(v, str) else ""))
    return f"{message.name}({', '.join(parts)})"


def _do_demo(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.panel import Panel

    from tiltcan.evaluation import decode_outputs, load_truth, score
    from tiltcan.logs import process_log, read_frames
    from tiltcan.sim import simulate
    from tiltcan.sim.logwriter import write_log
    from tiltcan.wire import Codec

    settings_from_args(args)  # a bad --config/--set fails before the simulation runs
    console = Console()
    out = args.output_dir
    out.mkdir(parents=True, exist_ok=True)
    sim_log, tilt_log = out / "sim.log", out / "tiltcan.log"

    with console.status(f"simulating '{args.scenario}' with '{args.vibration}' vibration for {args.seconds:g} s"):
        result = simulate(args.scenario, seconds=args.seconds, vibration=args.vibration, seed=args.seed)
        summary = write_log(result, sim_log)
    console.print(f"[bold]1. simulated[/bold] {summary.total} sensor frames -> {sim_log} (truth: {summary.truth})")
    if args.params is None:  # the rig as a calibrated user knows it
        args.params = out / "rig-params.toml"
        args.params.write_text(result.rig.params_toml())
        console.print(f"   rig parameters (as a perfect calibration would find them) -> {args.params}")
    settings = settings_from_args(args)

    with console.status("running the pipeline over the log"):
        report = process_log(sim_log, tilt_log, settings)
    console.print(f"[bold]2. processed[/bold] {report.frames_in} frames -> {report.frames_out} output frames -> {tilt_log}")

    frames = list(read_frames(tilt_log))
    series, bad = decode_outputs(frames)
    scores = score(series, load_truth(summary.truth), settle_s=1.0)
    console.print(scores_table(scores, f"3. error against the simulated truth (primary = {settings.estimation.primary})"))
    if bad:
        console.print(f"[red]{bad} output frames failed E2E[/red]")

    codec = Codec()
    estimate_id = codec.message("TiltEstimate").frame_id
    sample = [m for m in frames if m.arbitration_id == estimate_id][len(frames) // 20: len(frames) // 20 + 3]
    lines = [f"{_candump_line(m)}\n    {_cantools_text(codec, m)}" for m in sample]
    console.print(Panel("\n".join(lines), title="4. TiltEstimate frames (candump -L :: cantools decode)"))

    if not args.no_plot:
        png = _plot(result, series, out / "demo.png")
        if png:
            console.print(f"[bold]5. plot[/bold] {png}")
    console.print(
        "Next: replay on a real bus with [cyan]canplayer -I " + str(sim_log) + " vcan0=vcan0[/cyan] while "
        "[cyan]tiltcan run --channel vcan0[/cyan] runs, and watch with "
        "[cyan]candump -L vcan0 | python -m cantools decode dbc/tiltcan.dbc[/cyan]."
    )
    return 0


def _plot(result, series, path: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    top.plot(result.t, result.theta_deg, "k", lw=2, label="true tilt")
    for name, style in (("TiltAccel", dict(color="0.7", lw=0.5)), ("TiltPendulum", dict(lw=0.9)),
                        ("TiltAlg2", dict(lw=0.9)), ("TiltAngle", dict(lw=1.4))):
        s = series.get(name)
        if s is None:
            continue
        err = s.value - result.truth_at(s.t)
        top.plot(s.t, s.value, label=name, **style)
        bottom.plot(s.t, err, label=name, **style)
    top.set_ylim(result.theta_deg.min() - 10, result.theta_deg.max() + 10)
    top.set_ylabel("tilt, deg")
    top.legend(loc="upper right", fontsize=8)
    top.set_title(f"{result.scenario}, vibration {result.vibration}")
    bottom.set_ylabel("error, deg")
    bottom.set_xlabel("time, s")
    bottom.set_ylim(-5, 5)
    bottom.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
