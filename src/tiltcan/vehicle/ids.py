"""tiltcan's own IDs: moved by ``[ids]``, and checked against each other and the vehicle's DBC.

A collision is refused at start-up with one line naming both messages (``run``,
``process`` and ``config`` all load the settings through :func:`check_ids`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Iterable, Mapping

from tiltcan.errors import ConfigError

if TYPE_CHECKING:
    from tiltcan.config import Settings
    from tiltcan.vehicle.inputmap import InputMap, SourceOf

INPUT_MESSAGES = ("PendulumAngle", "GyroRate", "AccelXY", "PotAngle", "VehicleSpeed", "YawRate")


def ids_in_use(dbc_ids: Mapping[str, int], moved: Mapping[str, int], where: "SourceOf") -> dict[str, int]:
    """Every tiltcan message -> its ID in use (``moved`` over the DBC's); unknown names refused."""
    for name in moved:
        if name not in dbc_ids:
            raise ConfigError(f"{where(f'ids.{name}')}: 'ids.{name}': tiltcan's DBC has no message {name}")
    return {name: moved.get(name, fid) for name, fid in dbc_ids.items()}


def check_ids(settings: "Settings", in_use: Mapping[str, int], input_map: "InputMap",
              vehicle_messages: Iterable[object], where: "SourceOf") -> None:
    """Refuse two messages on one ID: tiltcan's own (those on the bus: outputs, and inputs
    read from tiltcan's frames), the vehicle messages mapped, and the vehicle DBC's."""
    listened = {ROLE_MESSAGE[role] for role in input_map.own}
    own = {name: fid for name, fid in in_use.items() if name not in INPUT_MESSAGES or name in listened}
    label = input_map.dbc_label or settings.vehicle.dbc

    def key(name: str) -> str:
        source = where(f"ids.{name}")
        if source == "defaults":  # the DBC's ID: the vehicle DBC named is what makes it collide
            source = where("vehicle.dbc")
        return f"{source}: 'ids.{name}'"

    seen: dict[int, str] = {}
    moved = settings.ids.moved()
    for name, fid in sorted(own.items(), key=lambda kv: (kv[1], kv[0] in moved)):  # blame the one moved
        if fid in seen:
            raise ConfigError(f"{key(name)}: tiltcan's {name} (0x{fid:03X}) collides with tiltcan's {seen[fid]} "
                              f"(0x{fid:03X})")
        seen[fid] = name
    for m in vehicle_messages:
        if getattr(m, "is_extended_frame", False):
            continue
        fid = int(m.frame_id)  # type: ignore[attr-defined]
        if fid in seen:
            mine = seen[fid]
            raise ConfigError(f"{key(mine)}: tiltcan's {mine} (0x{fid:03X}) collides with {m.name} "  # type: ignore[attr-defined]
                              f"(0x{fid:03X}) of vehicle DBC {label}; move it with ids.{mine} = <a free ID>")


ROLE_MESSAGE = {"pendulum": "PendulumAngle", "gyro": "GyroRate", "accel": "AccelXY", "pot": "PotAngle",
                "speed": "VehicleSpeed", "yaw": "YawRate"}
