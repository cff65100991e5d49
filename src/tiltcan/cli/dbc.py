"""``tiltcan dbc``: write the DBC in use (tiltcan's, with the IDs ``[ids]`` moved).

So that ``candump can0 | python -m cantools decode tiltcan-in-use.dbc`` decodes the IDs
actually on the bus, not the shipped defaults.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tiltcan.cli.common import add_settings_options, settings_from_args
from tiltcan.errors import ConfigError


def add_subparser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser(
        "dbc",
        help="write tiltcan's DBC with the IDs in use ([ids]), for cantools decode",
        description="Write tiltcan's DBC as configured: every message at the ID it is sent or received on "
                    "(the settings' [ids]), so candump | python -m cantools decode FILE reads the bus as it is.",
    )
    parser.add_argument("-o", "--output", type=Path, metavar="FILE", help="DBC file to write (default: stdout)")
    add_settings_options(parser)
    parser.set_defaults(func=_do_dbc)


def render_dbc(settings: object) -> str:
    from tiltcan.vehicle.wiring import wiring
    from tiltcan.wire import Codec

    codec = Codec(ids=wiring(settings).moved)  # type: ignore[arg-type]
    return str(codec.db.as_dbc_string())


def _do_dbc(args: argparse.Namespace) -> int:
    text = render_dbc(settings_from_args(args))
    if args.output is None:
        sys.stdout.write(text)
        return 0
    out = Path(args.output)
    if not out.parent.is_dir():
        raise ConfigError(f"output directory {str(out.parent)!r} does not exist")
    try:
        out.write_text(text)
    except OSError as exc:
        raise ConfigError(f"cannot write {str(out)!r}: {exc.strerror or exc}") from exc
    print(f"wrote {out}", file=sys.stderr)
    return 0
