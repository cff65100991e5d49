"""``tiltcan simulate``: write a simulated sensor log (any python-can format) and its truth."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from tiltcan.errors import TiltcanError

EXIT_OK = 0
EXIT_USAGE = 2
_PROGRESS_SECONDS = 10.0  # a progress bar for runs longer than this (simulated seconds; ~2 s of work)


def add_subparser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    parser = subparsers.add_parser(
        "simulate",
        help="simulate the pendulum rig and write a CAN log plus a truth sidecar",
        description=(
            "Simulate the pendulum-on-a-tilting-body rig (docs/physics.md) and write its sensor "
            "frames to a CAN log (format by extension: .log candump -L, .asc, .blf, .csv, .trc) "
            "and the truth to OUT.truth.npz."
        ),
    )
    parser.add_argument("-o", "--output", type=Path, metavar="OUT", help="log file to write (e.g. sim.log)")
    parser.add_argument("--scenario", default="sigmoid", metavar="NAME", help="scenario (default: sigmoid; see --list)")
    parser.add_argument("--seconds", type=float, metavar="S", help="duration, s (default: the scenario's)")
    parser.add_argument(
        "--vibration", metavar="LEVEL",
        help="none, idle, ride, harsh, or custom [BASE:]key=value,... (default: the scenario's)",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default: 0)")
    parser.add_argument("--rig", type=Path, metavar="FILE", help="rig TOML (see config/rig.toml)")
    parser.add_argument("--case", metavar="NAME",
                        help="a case of the evaluation library, CLASS/VARIANT/VIBRATION/RIG/sSEED as the comparison "
                             "names it (e.g. hold/8s@7.5/harsh/D/s2): its motion, vibration, rig, gyro and seed "
                             "(instead of --scenario; --rig, --seconds, --vibration still override)")
    parser.add_argument("--gyro-bias", type=float, metavar="DPS", help="the gyro's initial bias, deg/s (default: the scenario's)")
    parser.add_argument("--gyro-bias-walk", type=float, metavar="DPS/RTS",
                        help="the gyro bias's random walk, deg/s/sqrt(s) (default: the scenario's)")
    parser.add_argument("--release", metavar="PHI[,RATE]",
                        help="start the pendulum at PHI deg to the body turning at RATE deg/s ('body' = 0,0: "
                             "released along the body, power-up after a bump) instead of hanging world-down")
    mounting = parser.add_argument_group("3-D mounting errors (docs/physics.md M1-M4; on a vehicle scenario)")
    mounting.add_argument("--hinge-yaw", type=float, metavar="DEG",
                          help="the pendulum hinge yawed DEG off the vehicle's roll axis (braking swings it)")
    mounting.add_argument("--gyro-tilt", type=float, metavar="DEG",
                          help="the roll gyro tilted DEG toward the yaw axis (reads sin(DEG) x the yaw rate)")
    mounting.add_argument("--pitch-per-decel", type=float, metavar="DEG_PER_MS2",
                          help="the body pitches nose-down this many deg per m/s^2 of braking "
                               "(0.67 = 2 deg at 3 m/s^2; a roll gyro then reads r sin(pitch))")
    parser.add_argument("--channel", default="vcan0", help="interface name written into the log (default: vcan0)")
    parser.add_argument("--no-truth", action="store_true", help="do not write OUT.truth.npz")
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")
    parser.add_argument("--quiet", action="store_true", help="no progress or summary")
    parser.set_defaults(func=_do_simulate)
    return parser


def _list_scenarios() -> None:
    from tiltcan.sim.scenarios import SCENARIOS

    width = max(len(n) for n in SCENARIOS)
    for name, sc in SCENARIOS.items():
        print(f"{name:<{width}}  {sc.seconds:5.0f} s  vibration {sc.vibration:<5}  {sc.description}")


def _do_simulate(args: argparse.Namespace) -> int:
    if getattr(args, "list", False):
        _list_scenarios()
        return EXIT_OK
    try:
        return _run(args)
    except TiltcanError as exc:
        print(f"tiltcan simulate: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


def _run(args: argparse.Namespace) -> int:
    from tiltcan.errors import SimulationError
    from tiltcan.sim import load_rig, simulate
    from tiltcan.sim.logwriter import write_log
    from tiltcan.sim.scenarios import get_scenario

    if args.output is None:
        raise SimulationError("no output file: give -o OUT (e.g. -o sim.log)")
    out = Path(args.output)
    import dataclasses

    from tiltcan.sim.scenarios import Release

    seed, rig = args.seed, load_rig(args.rig) if args.rig is not None else None
    if args.case is not None:
        from tiltcan.sim.library import case_by_name

        case = case_by_name(args.case)
        scenario, seed, rig = case.scenario(), case.seed, rig or case.rig.rig
    else:
        scenario = get_scenario(args.scenario)
    if args.gyro_bias is not None or args.gyro_bias_walk is not None:
        gyro = scenario.sensors.gyro
        gyro = dataclasses.replace(
            gyro, bias_dps=gyro.bias_dps if args.gyro_bias is None else args.gyro_bias,
            bias_walk_dps_per_sqrt_s=gyro.bias_walk_dps_per_sqrt_s if args.gyro_bias_walk is None else args.gyro_bias_walk)
        if not all(map(math.isfinite, (gyro.bias_dps, gyro.bias_walk_dps_per_sqrt_s))) or gyro.bias_walk_dps_per_sqrt_s < 0:
            raise SimulationError("--gyro-bias must be finite and --gyro-bias-walk finite and >= 0")
        scenario = dataclasses.replace(scenario, sensors=dataclasses.replace(scenario.sensors, gyro=gyro))
    if args.release is not None:
        scenario = dataclasses.replace(scenario, release=Release.parse(args.release))
    errors = {k: v for k, v in (("hinge_yaw_deg", args.hinge_yaw), ("gyro_tilt_deg", args.gyro_tilt),
                                 ("pitch_deg_per_ms2", args.pitch_per_decel)) if v is not None}
    if errors:
        from tiltcan.sim.rig import Rig

        rig = (rig or Rig()).replace(**errors)
    seconds = scenario.seconds if args.seconds is None else args.seconds
    if not out.parent.is_dir():
        raise SimulationError(f"output directory {str(out.parent)!r} does not exist")
    from tiltcan.cli.progress import bar, fraction_callback

    quiet = args.quiet or seconds <= _PROGRESS_SECONDS
    with bar("simulating", total=1.0, quiet=quiet) as advance:
        result = simulate(scenario, seconds, args.vibration, seed, rig, progress=fraction_callback(advance))
    with bar(f"writing {out.name}", total=1.0, quiet=quiet) as advance:
        summary = write_log(result, out, channel=args.channel, truth=not args.no_truth,
                            progress=fraction_callback(advance))
    if not args.quiet:
        corrupt = sum(summary.corrupted.values())
        extra = f", {corrupt} corrupted" if corrupt else ""
        truth = f" + {summary.truth}" if summary.truth else ""
        print(f"{scenario.name}: {result.seconds:g} s, {summary.total} frames{extra} -> {out}{truth}",
              file=sys.stderr)
    return EXIT_OK
