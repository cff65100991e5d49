"""``tiltcan`` command line: one module per subcommand (``add_subparser`` + ``_do_<command>``)."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from tiltcan import __version__
from tiltcan.errors import ConfigError, TiltcanError

# Subcommand modules, in the order ``tiltcan --help`` lists them.
SUBCOMMANDS = ("run", "monitor", "process", "simulate", "demo", "evaluate", "calibrate", "config")

EXIT_OK = 0
EXIT_FAILURE = 1   # the work failed at run time (a bus that never opened, an unreadable log)
EXIT_USAGE = 2     # the command, a file or a setting named on it is wrong


def _subcommand_modules() -> list[object]:
    return [importlib.import_module(f"tiltcan.cli.{name}") for name in SUBCOMMANDS]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tiltcan",
        description="Vibration-proof tilt angle from a pendulum encoder and a gyro, on CAN.",
    )
    parser.add_argument("--version", action="version", version=f"tiltcan {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for module in _subcommand_modules():
        module.add_subparser(subparsers)  # type: ignore[attr-defined]
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one tiltcan command; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"tiltcan {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except TiltcanError as exc:
        print(f"tiltcan {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"tiltcan {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_FAILURE
