"""``tiltcan demo [--live]``: a simulated rig on a running scooter, through the real pipeline.

No hardware and no root. Offline (the default): simulate -> CAN log -> ``tiltcan
process`` -> score against the physics' truth. ``--live``: the sensor frames are played
in real time on python-can's in-process virtual bus (or ``--channel vcan0``), the real
daemon loop estimates, the monitor shows the bus live (:mod:`tiltcan.cli.demo_live`). Both
leave the input and output logs, the evaluation table, the figures and the commands
to replay and inspect them in the output folder.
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
    parser.add_argument("--no-plot", action="store_true", help="do not draw demo.png and figures/")
    parser.add_argument("--live", action="store_true",
                        help="play the frames in real time through the live daemon, with the monitor view")
    parser.add_argument("--interface", default="virtual", metavar="NAME",
                        help="with --live: python-can interface (default: virtual, in-process)")
    parser.add_argument("--channel", metavar="NAME",
                        help="with --live: CAN channel, e.g. vcan0 with --interface socketcan (default: a private virtual one)")
    parser.add_argument("--plain", action="store_true", help="with --live: plain monitor lines even on a terminal")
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
    from tiltcan.sim.logwriter import iter_frames, write_log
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

    if args.live:
        from tiltcan.cli.demo_live import run_live, virtual_channel

        channel = args.channel or (virtual_channel() if args.interface == "virtual" else "vcan0")
        settings = settings_from_args(args, **{"bus.interface": args.interface, "bus.channel": channel})
        console.print(f"[bold]2. live[/bold] playing {summary.total} frames in real time on {args.interface}:{channel}, "
                      f"the daemon (tiltcan run's loop) estimating, the monitor watching ({args.seconds:g} s)")
        run = run_live(result, list(iter_frames(result)), settings, out, live=False if args.plain else None)
        row = run.snapshot.message("TiltEstimate")
        console.print(f"   {run.frames_sent} frames played (latest {1000 * run.max_late_s:.1f} ms late), "
                      f"TiltEstimate cycle {row.period_ms or float('nan'):.2f} ms, daemon exit {run.daemon_code}; "
                      f"all frames seen -> {run.bus_log}, tiltcan's -> {run.output_log}, daemon log -> {run.daemon_log} "
                      f"({run.early_frames} INIT frames from before the first sensor frame not kept)")
    else:
        settings = settings_from_args(args)
        with console.status("running the pipeline over the log"):
            report = process_log(sim_log, tilt_log, settings)
        console.print(f"[bold]2. processed[/bold] {report.frames_in} frames -> {report.frames_out} output frames -> {tilt_log}")

    frames = list(read_frames(tilt_log))
    series, bad = decode_outputs(frames)
    truth = load_truth(summary.truth)
    scores = score(series, truth, settle_s=1.0)
    mode = "live" if args.live else "offline"
    table = scores_table(scores, f"3. error against the simulated truth ({mode}, primary = {settings.estimation.primary})")
    console.print(table)
    _write_table(out, table, scores, bad)
    if bad:
        console.print(f"[red]{bad} output frames failed E2E[/red]")

    codec = Codec()
    estimate_id = codec.message("TiltEstimate").frame_id
    estimates = [m for m in frames if m.arbitration_id == estimate_id]
    sample = estimates[len(estimates) // 4: len(estimates) // 4 + 3]
    lines = [f"{_candump_line(m)}\n    {_cantools_text(codec, m)}" for m in sample]
    console.print(Panel("\n".join(lines), title="4. TiltEstimate frames (candump -L :: cantools decode)"))

    if not args.no_plot:
        from tiltcan.evaluation import plots
        from tiltcan.evaluation.sources import Evaluated

        png = _plot(result, series, out / "demo.png")
        ev = Evaluated(series, bad, truth, str(summary.truth), False, sim_log)
        figures = plots.evaluation_figures(ev, scores, out / "figures", settle_s=1.0, title=f"{result.scenario} ({mode})")
        console.print(f"[bold]5. figures[/bold] {png} and {len(figures)} in {out / 'figures'}")
    commands = _write_commands(out, sim_log, tilt_log, args.params, live=args.live)
    console.print(f"[bold]6. next[/bold] replay and inspect: see {commands}")
    print(commands.read_text(), end="", flush=True)  # as they are: copy-paste, no wrapping
    return 0


def _write_table(out: Path, table, scores, bad: int) -> None:
    import json

    from rich.console import Console

    with (out / "evaluation.txt").open("w") as fh:
        Console(file=fh, width=100, no_color=True).print(table)
    (out / "evaluation.json").write_text(json.dumps({"e2e_failures": bad, "scores": [s.__dict__ for s in scores]},
                                                    indent=2) + "\n")


def _here(path: Path) -> Path:
    """``path`` relative to the working directory when it is below it (shorter commands)."""
    import os

    try:  # abspath, not resolve: the venv's python is a symlink to the system's
        return Path(os.path.abspath(path)).relative_to(Path.cwd())
    except ValueError:
        return path


def _write_commands(out: Path, sim_log: Path, tilt_log: Path, params: Path, live: bool) -> Path:
    import sys

    from tiltcan.resources import dbc_path

    dbc = _here(dbc_path())
    python = _here(Path(sys.executable))
    tiltcan = _here(Path(sys.executable).with_name("tiltcan"))
    bus_log = out / "bus.log"
    lines = [
        "# Replay the simulated sensors on a virtual bus with tiltcan running (root once for the link):",
        "sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0",
        f"{tiltcan} run --channel vcan0 --params {params} &",
        f"{tiltcan} monitor --channel vcan0            # the live view (another terminal)",
        f"canplayer -I {sim_log} vcan0=vcan0",
        "",
        "# Watch the bus as text:",
        f"candump -L vcan0 | {python} -m cantools decode --single-line {dbc}",
        "",
        "# Inspect the logs left here:",
        f"{python} -m cantools decode --single-line {dbc} < {tilt_log} | head",
        f"{tiltcan} evaluate {tilt_log} --truth {sim_log}.truth.npz --plot {out / 'figures'}",
        f"{tiltcan} evaluate {sim_log} --params {params}      # the same pipeline, offline",
    ]
    if live:
        lines += [f"canplayer -I {bus_log} vcan0=vcan0        # everything the monitor saw, inputs and outputs"]
    path = out / "commands.txt"
    path.write_text("\n".join(lines) + "\n")
    return path


def _plot(result, series, path: Path) -> Path | None:
    """The demo's overview: truth and the main estimates above, their errors below."""
    from tiltcan.evaluation import plots
    from tiltcan.errors import TiltcanError

    try:
        plt = plots._pyplot()
    except TiltcanError:  # no matplotlib: the figures are optional
        return None
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(12, 7.5), sharex=True)
    top.plot(result.t, result.theta_deg, "k", lw=2.4, label="true tilt", zorder=5)
    styles = (("TiltAccel", dict(color="0.65", lw=0.5, alpha=0.7), "accelerometer only"),
              ("TiltPendulum", dict(color="#1f77b4", lw=1.1), "raw pendulum"),
              ("TiltAlg2", dict(color="#ff7f0e", lw=0.9), "paper's Algorithm 2"),
              ("TiltAngle", dict(color="#2ca02c", lw=1.8), "primary estimate"))
    for name, style, what in styles:
        s = series.get(name)
        if s is None:
            continue
        top.plot(s.t, s.value, label=f"{name}: {what}", **style)
        if name != "TiltAccel":  # its error (tens of degrees) would hide the others
            bottom.plot(s.t, s.value - result.truth_at(s.t), label=name, **style)
    top.set_ylim(result.theta_deg.min() - 10, result.theta_deg.max() + 28)  # room for the legend
    top.set_ylabel("tilt, deg")
    top.legend(loc="upper right", ncols=2)
    top.grid(True, alpha=0.3)
    top.set_title(f"demo: {result.scenario}, vibration {result.vibration}, {result.seconds:g} s")
    bottom.axhline(0.0, color="black", lw=0.8)
    bottom.set_ylabel("error, deg")
    bottom.set_xlabel("time, s")
    bottom.set_ylim(-5, 5)
    bottom.legend(loc="upper right", ncols=3)
    bottom.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
