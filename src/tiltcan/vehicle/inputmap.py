"""The input map: which frame each input role comes from, built from the settings.

A role is read from tiltcan's own frame (the default: its E2E-protected message of the
spec) or, when ``[inputs.<role>] message`` is set, from a message of the vehicle's DBC
(``[vehicle] dbc``), decoded by a :class:`~tiltcan.vehicle.decode.VehicleRole`. Every
error is a :class:`ConfigError` naming the file and the dotted key.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Mapping

from tiltcan.errors import ConfigError, DatabaseError
from tiltcan.vehicle import units
from tiltcan.vehicle.dbc import load_vehicle_dbc, opendbc_available

if TYPE_CHECKING:
    from tiltcan.config import Settings
    from tiltcan.pipeline.settings import InputSettings
    from tiltcan.vehicle.decode import VehicleRole

# Per role: tiltcan's own message and its value signals (the spec's names).
ROLE_SIGNALS = {
    "pendulum": ("PendulumAngle", ("PendulumAngle",)),
    "gyro": ("GyroRate", ("GyroRate",)),
    "accel": ("AccelXY", ("AccelX", "AccelY")),
    "pot": ("PotAngle", ("PotAngle",)),
    "speed": ("VehicleSpeed", ("VehicleSpeed",)),
    "yaw": ("YawRate", ("YawRate",)),
}
_COUNTER_NAMES = ("COUNTER", "Counter", "_BZ", "_CNT", "AliveCounter", "_Counter")
_CHECKSUM_NAMES = ("CHECKSUM", "Checksum", "_CRC", "CRC")
CAN_EFF_FLAG = 0x80000000
CAN_EFF_MASK = 0x1FFFFFFF
CAN_SFF_MASK = 0x7FF

SourceOf = Callable[[str], str]  # dotted key -> "config file X" (where the value came from)


def j1939_pgn(can_id: int) -> int:
    """The PGN of a 29-bit J1939 ID (a PDU1 PGN without its destination address)."""
    pgn = (can_id >> 8) & 0x3FFFF
    return pgn & 0x3FF00 if (pgn >> 8) & 0xFF < 240 else pgn


@dataclass(frozen=True)
class KernelFilter:
    can_id: int
    can_mask: int
    extended: bool

    def as_python_can(self) -> dict[str, object]:
        return {"can_id": self.can_id, "can_mask": self.can_mask, "extended": self.extended}


class InputMap:
    """Roles read from tiltcan's frames (``own``: role -> frame ID) and from the vehicle's."""

    def __init__(self, own: dict[str, int], vehicle: dict[str, "VehicleRole"], dbc_label: str = "") -> None:
        self.own = own
        self.vehicle = vehicle
        self.dbc_label = dbc_label
        self.by_id: dict[tuple[int, bool], list[VehicleRole]] = {}
        self.by_pgn: dict[int, list[VehicleRole]] = {}
        for role in vehicle.values():
            if role.pgn is not None:
                self.by_pgn.setdefault(role.pgn, []).append(role)
            else:
                self.by_id.setdefault((role.frame_id, role.extended), []).append(role)

    def fresh(self) -> "InputMap":
        """This map with fresh counter state: each pipeline or batch run takes its own."""
        return InputMap(self.own, {name: role.fresh() for name, role in self.vehicle.items()}, self.dbc_label)

    def vehicle_routes(self, can_id: int, extended: bool) -> list["VehicleRole"]:
        """The vehicle roles a received frame carries ([] for a foreign frame)."""
        found = self.by_id.get((can_id, extended), [])
        if extended and self.by_pgn:
            sa = can_id & 0xFF
            found = found + [r for r in self.by_pgn.get(j1939_pgn(can_id), ())
                             if r.source_address is None or r.source_address == sa]
        return found

    def kernel_filters(self) -> list[KernelFilter]:
        """One SocketCAN receive filter per input frame: nothing else wakes the reader."""
        out = [KernelFilter(fid, CAN_SFF_MASK, False) for fid in sorted(set(self.own.values()))]
        seen = set()
        for role in self.vehicle.values():
            if role.pgn is not None:
                pdu1 = (role.pgn >> 8) & 0xFF < 240
                mask = (0x3FF00 if pdu1 else 0x3FFFF) << 8
                can_id = role.pgn << 8
                if role.source_address is not None:
                    mask |= 0xFF
                    can_id |= role.source_address
                key = (can_id, mask, True)
            else:
                key = (role.frame_id, CAN_EFF_MASK if role.extended else CAN_SFF_MASK, role.extended)
            if key not in seen:
                seen.add(key)
                out.append(KernelFilter(*key))
        return out


def _find_message(db: object, spec: str, where: str, label: str) -> object:
    messages = db.messages  # type: ignore[attr-defined]
    by_name = {m.name: m for m in messages}
    if spec in by_name:
        return by_name[spec]
    try:
        fid = int(spec, 0)
    except ValueError:
        raise ConfigError(f"{where}: vehicle DBC {label} has no message {spec!r}") from None
    for m in messages:
        if m.frame_id == fid or (m.is_extended_frame and m.frame_id & CAN_EFF_MASK == fid & CAN_EFF_MASK):
            return m
    raise ConfigError(f"{where}: vehicle DBC {label} has no message with ID {spec}")


def _find_signal(message: object, name: str, where: str) -> object:
    for s in message.signals:  # type: ignore[attr-defined]
        if s.name == name:
            return s
    raise ConfigError(f"{where}: message {message.name} has no signal {name!r}")  # type: ignore[attr-defined]


def _auto_signal(message: object, suffixes: tuple[str, ...]) -> str | None:
    for s in message.signals:  # type: ignore[attr-defined]
        if s.name in suffixes or any(s.name.endswith(x) for x in suffixes if x[0] in "_CA"):
            return s.name
    return None


def _role_limits(role: str, own_limits: Mapping[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    return {sig: own_limits.get(sig, (-float("inf"), float("inf"))) for sig in ROLE_SIGNALS[role][1]}


def build_vehicle_role(role: str, s: "InputSettings", dbc_spec: str, key: str, source_of: SourceOf,
                       own_limits: Mapping[str, tuple[float, float]]) -> "VehicleRole":
    from tiltcan.vehicle.decode import ValueSignal, VehicleRole
    from tiltcan.vehicle.integrity import opendbc_checksum

    def where(field: str) -> str:
        source = source_of(f"{key}.{field}")
        if source == "defaults":  # a key left unset: the file that mapped the role is at fault
            source = source_of(f"{key}.message")
        return f"{source}: '{key}.{field}'"

    if not dbc_spec:
        raise ConfigError(f"{where('message')}: a vehicle message needs [vehicle] dbc")
    try:
        vdbc = load_vehicle_dbc(dbc_spec)
    except DatabaseError as exc:
        raise ConfigError(f"{source_of('vehicle.dbc')}: 'vehicle.dbc': {exc}") from exc
    message = _find_message(vdbc.db, s.message, where("message"), vdbc.label)
    names = ROLE_SIGNALS[role][1]
    chosen = (s.signal, s.signal_y) if role == "accel" else (s.signal,)
    limits = _role_limits(role, own_limits)
    values = []
    for target, field, name in zip(names, ("signal", "signal_y"), chosen):
        if not name:
            raise ConfigError(f"{where(field)}: set the signal of {message.name} that carries {target}")
        sig = _find_signal(message, name, where(field))
        unit = s.unit or units.unit_of(sig.unit)
        if unit is None:
            raise ConfigError(f"{where('unit')}: {message.name}.{name}'s unit {sig.unit!r} is not one tiltcan "
                              f"knows unambiguously; state it (one of {', '.join(u for u in units.UNIT_FACTORS)})")
        try:
            f = units.factor(role, unit)
        except ValueError as exc:
            raise ConfigError(f"{where('unit')}: {exc}") from exc
        conv = sig.conversion

        def to_scaled(raw: int, _c=conv) -> float:
            return float(_c.raw_to_scaled(raw, decode_choices=False))

        lo, hi = limits[target]
        values.append(ValueSignal(target, name, to_scaled, f * s.scale * s.sign, s.offset, lo, hi))
    direction = quality = None
    if s.direction:
        direction = (_find_signal(message, s.direction, where("direction")).name, s.direction_negative)
    if s.quality:
        quality = (_find_signal(message, s.quality, where("quality")).name, s.quality_valid)
    check = s.check
    counter_name = s.counter or _auto_signal(message, _COUNTER_NAMES)
    checksum = counter_bits = None
    if s.counter:
        _find_signal(message, s.counter, where("counter"))
    if check == "e2e":
        raise ConfigError(f"{where('check')}: e2e is tiltcan's own protection; {message.name} is the vehicle's "
                          "(use vehicle, counter or none)")
    if check in ("auto", "vehicle"):
        if check == "vehicle" or opendbc_available():
            checksum, counter_bits = opendbc_checksum(vdbc.opendbc_name, message.frame_id, where("check"))
            if check == "vehicle" and checksum is None:
                raise ConfigError(f"{where('check')}: opendbc knows no checksum for {message.name} of {vdbc.label} "
                                  "(use counter or none)")
        elif _auto_signal(message, _CHECKSUM_NAMES):
            raise ConfigError(f"{where('check')}: {message.name} carries a checksum; checking it needs opendbc "
                              "(pip install tiltcan[vehicle]), or set check = counter or none")
        if checksum is None:
            check = "counter" if counter_name else "none"
        else:
            check = "vehicle"
    counter = None
    if check in ("vehicle", "counter"):
        if counter_bits is not None and not s.counter:
            counter = (None, counter_bits[1])
        elif counter_name:
            counter = (counter_name, int(_find_signal(message, counter_name, where("counter")).length))
        elif check == "counter":
            raise ConfigError(f"{where('check')}: {message.name} has no counter signal; name it with "
                              f"'{key}.counter' or use check = none")
    extended = bool(message.is_extended_frame)
    pgn = j1939_pgn(message.frame_id) if extended else None
    sa = s.source_address if s.source_address >= 0 else None
    if sa is not None and pgn is None:
        raise ConfigError(f"{where('source_address')}: {message.name} is not a J1939 (29-bit) message")
    return VehicleRole(role, message, tuple(values), check=check, checksum=checksum, counter=counter,
                       counter_bits=counter_bits if counter and counter[0] is None else None,
                       direction=direction, quality=quality, invalid_raw=frozenset(s.invalid_raw),
                       invalid_above=s.invalid_above_raw if s.invalid_above_raw >= 0 else None, source_address=sa, pgn=pgn)


def build_input_map(settings: "Settings", own_ids: Mapping[str, int],
                    own_limits: Mapping[str, tuple[float, float]],
                    source_of: SourceOf = lambda key: "settings") -> InputMap:
    """The map of ``settings``; ``own_ids``: tiltcan's message name -> ID in use."""
    own, vehicle = {}, {}
    for role, (own_message, _signals) in ROLE_SIGNALS.items():
        s = getattr(settings.inputs, role)
        if s.message:
            vehicle[role] = build_vehicle_role(role, s, settings.vehicle.dbc, f"inputs.{role}", source_of, own_limits)
        else:
            own[role] = own_ids[own_message]
    label = load_vehicle_dbc(settings.vehicle.dbc).label if vehicle else ""
    return InputMap(own, vehicle, label)
