"""Where the shipped DBC and default configuration live.

A wheel carries them in ``tiltcan/data/``; an editable install or a source checkout
uses the top-level ``dbc/`` and ``config/`` folders, which are the source of truth.
"""

from pathlib import Path

_PACKAGE_DATA = Path(__file__).resolve().parent / "data"
_SOURCE_TREE = Path(__file__).resolve().parents[2]


def _find(folder: str, name: str) -> Path:
    packaged = _PACKAGE_DATA / name
    if packaged.is_file():
        return packaged
    return _SOURCE_TREE / folder / name


def dbc_path() -> Path:
    """The shipped ``tiltcan.dbc``."""
    return _find("dbc", "tiltcan.dbc")


def j1939_dbc_path() -> Path:
    """The shipped ``tiltcan_j1939.dbc`` (the J1939 profile's PGNs, extended IDs)."""
    return _find("dbc", "tiltcan_j1939.dbc")


def default_config_path() -> Path:
    """The shipped, fully documented ``tiltcan.toml``."""
    return _find("config", "tiltcan.toml")


def default_params_path() -> Path:
    """The shipped example parameter file (the schema of calibrated parameters)."""
    return _find("config", "params.toml")


def vehicle_dbc_path(name: str) -> Path:
    """A vehicle DBC shipped with tiltcan (``dbc/vehicles/NAME``, ``[vehicle] dbc = "tiltcan:NAME"``)."""
    return _find("dbc/vehicles", name)
