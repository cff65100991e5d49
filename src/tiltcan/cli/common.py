"""Options several subcommands share."""

from __future__ import annotations

import argparse
from pathlib import Path

from tiltcan.config import Settings, load_settings


def add_settings_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, metavar="FILE", help="configuration TOML (see config/tiltcan.toml)")
    parser.add_argument("--params", type=Path, metavar="FILE", help="calibrated parameter TOML (see config/params.toml)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="override one setting, e.g. --set estimation.primary=alg2 (repeatable)",
    )


def _parse_value(text: str) -> object:
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string


def settings_from_args(args: argparse.Namespace, **overrides: object) -> Settings:
    """defaults < --config < --params < --set < the command's own flags, in one merge."""
    from tiltcan.errors import ConfigError

    merged: dict[str, object] = {}
    for item in getattr(args, "set", []) or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        merged[key.strip()] = _parse_value(value.strip())
    merged.update({k: v for k, v in overrides.items() if v is not None})
    return load_settings(getattr(args, "config", None), getattr(args, "params", None), merged)
