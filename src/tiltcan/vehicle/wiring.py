"""The wire as configured: tiltcan's IDs in use and the input map, checked once.

``load_settings`` calls :func:`validate` (errors name the file and the dotted key); the
pipeline, the batch engine and the live loop take :func:`wiring` of their settings.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

from tiltcan.errors import ConfigError
from tiltcan.vehicle.ids import check_ids, ids_in_use
from tiltcan.vehicle.inputmap import ROLE_SIGNALS, InputMap, SourceOf, build_input_map

if TYPE_CHECKING:
    from tiltcan.config import Settings


@dataclass(frozen=True)
class Wiring:
    ids: dict[str, int]          # every tiltcan message -> its ID in use
    moved: dict[str, int]        # only those [ids] moved
    input_map: InputMap


def is_default(settings: "Settings") -> bool:
    """Nothing moved or mapped: tiltcan's DBC as it is (no vehicle DBC to read)."""
    return (not settings.vehicle.dbc and not settings.ids.moved()
            and not any(getattr(settings.inputs, role).message for role in ROLE_SIGNALS))


def _own_tables() -> tuple[dict[str, int], dict[str, tuple[float, float]]]:
    from tiltcan.wire.table import load_table

    table = load_table()
    ids = {m.name: m.frame_id for m in table.messages}
    limits = {s.name: (s.minimum, s.maximum) for m in table.messages for s in m.signals}
    return ids, limits


def _check_own_roles(settings: "Settings", source_of: SourceOf) -> None:
    for role in ROLE_SIGNALS:
        s = getattr(settings.inputs, role)
        if not s.message and s.check == "vehicle":
            key = f"inputs.{role}.check"
            raise ConfigError(f"{source_of(key)}: '{key}': vehicle applies to a vehicle message; "
                              f"set inputs.{role}.message, or use e2e, counter or none on tiltcan's frame")


def validate(settings: "Settings", source_of: SourceOf = lambda key: "settings") -> Wiring:
    _check_own_roles(settings, source_of)
    dbc_ids, limits = _own_tables()
    moved = settings.ids.moved()
    in_use = ids_in_use(dbc_ids, moved, source_of)
    imap = build_input_map(settings, in_use, limits, source_of)
    vehicle_messages: list[object] = []
    if settings.vehicle.dbc:
        from tiltcan.errors import DatabaseError
        from tiltcan.vehicle.dbc import load_vehicle_dbc

        try:
            vehicle_messages = list(load_vehicle_dbc(settings.vehicle.dbc).db.messages)
        except DatabaseError as exc:
            raise ConfigError(f"{source_of('vehicle.dbc')}: 'vehicle.dbc': {exc}") from exc
    check_ids(settings, in_use, imap, vehicle_messages, source_of)
    return Wiring(in_use, moved, imap)


@lru_cache(maxsize=16)
def wiring(settings: "Settings") -> Wiring:
    """The wiring of validated settings (cached per settings)."""
    return validate(settings)
