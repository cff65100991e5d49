"""``tiltcan`` command line: one module per subcommand (``add_subparser`` + ``_do_<command>``)."""

from __future__ import annotations

import argparse
import gc
import importlib
import sys
from typing import Sequence

from tiltcan import __version__
from tiltcan.errors import ConfigError, TiltcanError

# Subcommand modules, in the order ``tiltcan --help`` lists them.
SUBCOMMANDS = ("run", "monitor", "process", "simulate", "demo", "evaluate", "calibrate", "config", "dbc")

EXIT_OK = 0
EXIT_FAILURE = 1   # the work failed at run time (a bus that never opened, an unreadable log)
EXIT_USAGE = 2     # the command, a file or a setting named on it is wrong


# Start-up of a ``tiltcan`` process allocates objects that live as long as it (modules,
# classes, numpy's tables): the cyclic collector's ~50 passes over them while they are
# created free nothing and cost ~5-8 ms of a 0.2 s ``tiltcan process``. console_main pauses
# the collector; end_startup freezes what start-up made (never walked again) and resumes it.
_startup_paused = False


def end_startup() -> None:
    """Start-up is over: freeze what it allocated and turn the collector back on.

    A no-op unless :func:`console_main` paused the collector (in-process callers of
    :func:`main` keep theirs as it is), and after the first call. :func:`main` calls it
    before the command runs, unless the subcommand sets ``ends_startup`` and calls it
    itself once its own imports are done."""
    global _startup_paused
    if _startup_paused:
        _startup_paused = False
        gc.freeze()
        gc.enable()


def _subcommand_modules(only: str | None = None) -> list[object]:
    names = (only,) if only in SUBCOMMANDS else SUBCOMMANDS
    return [importlib.import_module(f"tiltcan.cli.{name}") for name in names]


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The full parser; with ``only`` a known subcommand, just that one (start-up: the other
    subcommands' modules are not imported when the command line names one)."""
    parser = argparse.ArgumentParser(
        prog="tiltcan",
        description="Vibration-proof tilt angle from a pendulum encoder and a gyro, on CAN.",
    )
    parser.add_argument("--version", action="version", version=f"tiltcan {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for module in _subcommand_modules(only):
        module.add_subparser(subparsers)  # type: ignore[attr-defined]
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one tiltcan command; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv else None)
    args = parser.parse_args(argv)
    if not getattr(args, "ends_startup", False):
        end_startup()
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


def console_main() -> None:
    """The ``tiltcan`` script and ``python -m tiltcan``: :func:`main` as a whole process.

    What is alive when the command is done lives until exit: frozen, the interpreter's
    final collection does not walk it (~10 ms of a 0.25 s ``tiltcan process``); the
    command's files are closed by then. The collector is paused for start-up (see
    :func:`end_startup`)."""
    global _startup_paused
    if gc.isenabled():
        gc.disable()
        _startup_paused = True
    try:
        code = main()
    finally:
        end_startup()  # a no-op once the command has called it
    gc.freeze()
    sys.exit(code)
