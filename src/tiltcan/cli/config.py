"""``tiltcan config``: print the effective settings as documented TOML."""

from __future__ import annotations

import argparse
import sys

from tiltcan.cli.common import add_settings_options, settings_from_args
from tiltcan.config.document import render_toml
from tiltcan.config.model import Settings


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "config",
        help="print the effective settings (after every layer) as documented TOML",
        description="Merge defaults < --config < --params < --set and print the result, every key documented.",
    )
    parser.add_argument("--defaults", action="store_true", help="print the built-in defaults only")
    add_settings_options(parser)
    parser.set_defaults(func=_do_config)


def _do_config(args: argparse.Namespace) -> int:
    settings = Settings() if args.defaults else settings_from_args(args)
    sys.stdout.write(render_toml(settings))
    return 0
