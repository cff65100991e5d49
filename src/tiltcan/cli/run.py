"""``tiltcan run``: the live daemon on a CAN bus (SocketCAN by default)."""

from __future__ import annotations

import argparse
import gc
import logging
from pathlib import Path

from tiltcan.cli.common import add_settings_options, settings_from_args
from tiltcan.live.settings import LOG_LEVELS


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run",
        help="run the estimator live on a CAN bus (the systemd service)",
        description=(
            "Read sensor frames from a CAN bus, estimate the tilt and send the output "
            "frames at their DBC cycle times until SIGTERM/SIGINT. SIGHUP reloads the "
            "configuration and parameter files. Speaks sd_notify when run by systemd."
        ),
    )
    add_settings_options(parser)
    parser.add_argument("--interface", metavar="NAME", help="python-can interface (default: bus.interface, socketcan)")
    parser.add_argument("--channel", metavar="NAME", help="CAN channel, e.g. can0 (default: bus.channel)")
    parser.add_argument("--log-level", choices=LOG_LEVELS, help="log level on stderr (default: daemon.log_level)")
    parser.add_argument(
        "--state", type=Path, metavar="FILE",
        help="live supervision's state file: the last good parameters, resumed at start and rewritten "
             "(atomically) after each accepted update (under systemd: /var/lib/tiltcan/IFACE.supervision.json)",
    )
    parser.set_defaults(func=_do_run)


def _load(args: argparse.Namespace):  # -> Settings
    return settings_from_args(
        args,
        **{"bus.interface": args.interface, "bus.channel": args.channel, "daemon.log_level": args.log_level},
    )


def _do_run(args: argparse.Namespace) -> int:
    from tiltcan.live.daemon import Daemon
    from tiltcan.live.logsetup import configure_logging

    settings = _load(args)  # ConfigError: one line, exit 2 (the CLI's main)
    if args.state is not None:
        from tiltcan.supervision.state import check_writable

        check_writable(args.state)
    configure_logging(settings.daemon.log_level)
    daemon = Daemon(settings, reload=lambda: _load(args), state_path=args.state)
    # everything built so far lives as long as the process: keep it out of the
    # collector's way, so collections stay short while the loop ticks
    gc.collect()
    gc.freeze()
    restore = daemon.install_signal_handlers()
    try:
        return daemon.run()  # BusError when the bus cannot be opened: one line, exit 1
    finally:
        restore()
        logging.shutdown()
