"""The vehicle's DBC: a path, or ``opendbc:NAME`` for one the opendbc package ships."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from tiltcan.errors import DatabaseError

if TYPE_CHECKING:
    import cantools.database

OPENDBC = "opendbc:"
TILTCAN = "tiltcan:"  # a vehicle DBC shipped with tiltcan (dbc/vehicles/)


@dataclass(frozen=True)
class VehicleDbc:
    """A loaded vehicle DBC: the cantools database and what opendbc calls it."""

    spec: str               # as configured
    path: Path | None       # the file, when there is one
    opendbc_name: str       # the name opendbc's DBC() takes (a path or a shipped name)
    db: "cantools.database.Database"

    @property
    def label(self) -> str:
        return self.path.name if self.path is not None else self.spec


def opendbc_available() -> bool:
    try:
        import opendbc.can  # noqa: F401
    except ImportError:
        return False
    return True


def _opendbc_content(name: str) -> tuple[Path | None, str]:
    try:
        import opendbc
    except ImportError as exc:
        raise DatabaseError(
            f"vehicle DBC {OPENDBC}{name}: the opendbc package is not installed (pip install tiltcan[vehicle])") from exc
    path = Path(opendbc.DBC_PATH) / f"{name}.dbc"
    if path.is_file():
        return path, path.read_text(encoding="utf-8", errors="replace")
    content = opendbc.get_generated_dbcs().get(name)
    if content is None:
        raise DatabaseError(f"vehicle DBC {OPENDBC}{name}: opendbc ships no DBC of that name")
    return None, content


@lru_cache(maxsize=8)
def load_vehicle_dbc(spec: str) -> VehicleDbc:
    """Load the vehicle DBC named by ``spec`` (cached per process)."""
    import cantools

    if spec.startswith(OPENDBC):
        name = spec[len(OPENDBC):]
        path, content = _opendbc_content(name)
        opendbc_name = name
    else:
        if spec.startswith(TILTCAN):
            from tiltcan.resources import vehicle_dbc_path

            path = vehicle_dbc_path(spec[len(TILTCAN):])
        else:
            path = Path(spec)
        try:
            content = path.read_text(encoding="utf-8", errors="replace")
        except FileNotFoundError as exc:
            raise DatabaseError(f"vehicle DBC {path}: no such file") from exc
        except OSError as exc:
            raise DatabaseError(f"vehicle DBC {path}: cannot read: {exc.strerror or exc}") from exc
        opendbc_name = str(path)
    try:
        # not strict: production DBCs carry overlapping multiplexed signals and odd ranges
        db = cantools.database.load_string(content, database_format="dbc", strict=False)
    except Exception as exc:  # cantools raises several unrelated parse error types
        raise DatabaseError(f"vehicle DBC {spec}: not a valid DBC: {exc}") from exc
    return VehicleDbc(spec, path, opendbc_name, db)
