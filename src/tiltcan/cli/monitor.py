"""``tiltcan monitor``: a read-only live view of the bus, decoded with the DBC."""

from __future__ import annotations

import argparse
from pathlib import Path

from tiltcan.cli.common import add_settings_options, settings_from_args


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "monitor",
        help="watch the bus live: tilt, status, diagnostics, cycle times, E2E (never sends)",
        description=(
            "Receive every frame on a CAN bus (never send) and show, decoded with the DBC: "
            "TiltEstimate with a sparkline, every TiltAlgorithms, TiltDiag and TiltParams signal "
            "(counters with their rate of change), each message's measured cycle time against its "
            "GenMsgCycleTime, E2E verdicts and the input sensors' rates. On a terminal a live view; "
            "piped or in the journal one plain line per second. Survives link down/up."
        ),
    )
    parser.add_argument("--interface", metavar="NAME", help="python-can interface (default: bus.interface, socketcan)")
    parser.add_argument("--channel", metavar="NAME", help="CAN channel, e.g. can0 (default: bus.channel)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    parser.add_argument("--record", type=Path, metavar="FILE", help="also write every frame seen to FILE (candump -L .log)")
    parser.add_argument("--plain", action="store_true", help="plain lines even on a terminal")
    add_settings_options(parser)
    parser.set_defaults(func=_do_monitor)


def _do_monitor(args: argparse.Namespace) -> int:
    from tiltcan.errors import ConfigError
    from tiltcan.monitor.loop import Monitor

    settings = settings_from_args(args, **{"bus.interface": args.interface, "bus.channel": args.channel})
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration {args.duration:g}: must be > 0 seconds")
    if args.record is not None and args.record.suffix != ".log":
        raise ConfigError(f"--record {args.record}: must end in .log (candump -L format)")
    if args.record is not None:
        _check_writable(args.record)
    from tiltcan.monitor.stats import BusStats
    from tiltcan.vehicle.wiring import wiring
    from tiltcan.wire import Codec

    # tiltcan's messages at the IDs in use; a car's own frames count as "not in the DBC"
    stats = BusStats(Codec(ids=wiring(settings).moved))
    monitor = Monitor(settings.bus, duration_s=args.duration, record=args.record,
                      live=False if args.plain else None, stats=stats)
    restore = monitor.install_signal_handlers()
    try:
        return monitor.run()  # BusError when the bus cannot be opened: one line, exit 1
    finally:
        restore()


def _check_writable(path: Path) -> None:
    """Refuse an unwritable --record now: the frames are written from the first one seen,
    and a monitor left running for hours must not find out only when it stops."""
    from tiltcan.errors import ConfigError

    existed = path.exists()
    try:
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise ConfigError(f"--record {path}: cannot write: {exc.strerror or exc}") from exc
    if not existed:
        path.unlink(missing_ok=True)  # created by the probe only; the run creates it again
