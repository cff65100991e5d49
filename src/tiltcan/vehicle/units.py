"""Units of a vehicle signal, and the factor to the role's unit (the spec's: deg, deg/s, m/s^2, m/s)."""

from __future__ import annotations

import math

# quantity of each input role, in the spec's units
ROLE_QUANTITY = {"pendulum": "angle", "pot": "angle", "gyro": "rate", "yaw": "rate",
                 "accel": "acceleration", "speed": "speed"}
_G = 9.80665
_DEG = 180.0 / math.pi

# unit -> (quantity, factor to the spec's unit of that quantity)
UNIT_FACTORS: dict[str, tuple[str, float]] = {
    "km/h": ("speed", 1 / 3.6), "mph": ("speed", 0.44704), "m/s": ("speed", 1.0),
    "deg/s": ("rate", 1.0), "rad/s": ("rate", _DEG),
    "g": ("acceleration", _G), "m/s^2": ("acceleration", 1.0),
    "deg": ("angle", 1.0), "rad": ("angle", _DEG),
}
# DBC unit strings seen in the wild, folded (lower case, no spaces), that name one unit only
_ALIASES = {
    "km/h": "km/h", "kph": "km/h", "kmh": "km/h", "kmph": "km/h", "unit_kilometerperhour": "km/h",
    "mph": "mph", "mi/h": "mph", "unit_milesperhour": "mph",
    "m/s": "m/s", "unit_meterpersecond": "m/s", "unit_meterperseco": "m/s",
    "deg/s": "deg/s", "°/s": "deg/s", "deg/sec": "deg/s", "dps": "deg/s", "unit_degreofarcpersecon": "deg/s",
    "rad/s": "rad/s", "unit_radianpersecond": "rad/s",
    "g": "g", "unit_forceofgravi": "g",
    "m/s^2": "m/s^2", "m/s2": "m/s^2", "m/s²": "m/s^2", "m/s/s": "m/s^2", "unit_meterperseconsquar": "m/s^2",
    "deg": "deg", "°": "deg", "unit_degreofarc": "deg",
    "rad": "rad",
}


def unit_of(dbc_unit: str | None) -> str | None:
    """The unit a DBC unit string names unambiguously, or None."""
    if not dbc_unit:
        return None
    return _ALIASES.get("".join(dbc_unit.split()).lower())


def factor(role: str, unit: str) -> float:
    """Factor from ``unit`` to the role's spec unit; ValueError when it is another quantity."""
    quantity, f = UNIT_FACTORS[unit]
    want = ROLE_QUANTITY[role]
    if quantity != want:
        raise ValueError(f"unit {unit} is a {quantity}, input {role} needs an {want}" if want[0] in "aeiou"
                         else f"unit {unit} is a {quantity}, input {role} needs a {want}")
    return f
