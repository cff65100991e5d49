"""Reading a TOML file with errors that name the file and say what is wrong."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tiltcan.errors import ConfigError, TiltcanError


def read_toml(path: Path | str, what: str, error: type[TiltcanError] = ConfigError) -> dict[str, Any]:
    """Parse ``path``; any failure is ``error("<what> <path>: <reason>")``."""
    import tomllib  # here, not at the top: ~2 ms of start-up that ``tiltcan process`` without a file skips

    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise error(f"{what} {path}: no such file") from exc
    except IsADirectoryError as exc:
        raise error(f"{what} {path}: is a directory, not a TOML file") from exc
    except PermissionError as exc:
        raise error(f"{what} {path}: permission denied") from exc
    except OSError as exc:
        raise error(f"{what} {path}: cannot read: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise error(f"{what} {path}: not valid UTF-8 text") from exc
