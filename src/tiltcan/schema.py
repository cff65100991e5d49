"""How a subsystem declares its settings.

Each subsystem owns a frozen dataclass of its settings; every field is declared with
:func:`setting`, which records the unit, the allowed range or choices and a one-line
description. :mod:`tiltcan.config` walks these dataclasses to merge the layers
(defaults < config file < params file < command line), to validate every value once,
and to name the offending key in its errors. Subsystems import nothing else from the
configuration machinery.
"""

from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

_T = TypeVar("_T")


def settings_dataclass(cls: type[_T]) -> type[_T]:
    """``@dataclass(frozen=True)`` for a settings table, with ``__repr__``, ``__eq__`` and
    ``__hash__`` shared by every table instead of generated per class: each generated method
    is one ``exec`` at import, and the settings tree's ~25 classes are imported by every
    command (``import tiltcan.config`` 75 -> 70 ms). They behave as the generated ones do:
    equal when of the same class with equal fields, hashed and shown by their fields."""
    cls = dataclass(frozen=True, repr=False, eq=False)(cls)
    cls.__repr__ = _repr  # type: ignore[method-assign]
    cls.__eq__ = _eq  # type: ignore[method-assign]
    cls.__hash__ = _hash  # type: ignore[method-assign]
    return cls


def _values(obj: Any) -> tuple[Any, ...]:
    return tuple(getattr(obj, f.name) for f in fields(obj) if f.compare)


def _repr(self: Any) -> str:
    body = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in fields(self) if f.repr)
    return f"{type(self).__qualname__}({body})"


def _eq(self: Any, other: Any) -> Any:
    if other.__class__ is self.__class__:
        return _values(self) == _values(other)
    return NotImplemented


def _hash(self: Any) -> int:
    return hash(_values(self))


def setting(
    default: Any,
    *,
    doc: str,
    unit: str = "",
    min: float | None = None,
    max: float | None = None,
    choices: tuple[Any, ...] | None = None,
    exclusive_min: bool = False,
) -> Any:
    """A dataclass field with the metadata the configuration loader validates against.

    ``min``/``max`` bound numbers (inclusive unless ``exclusive_min``); ``choices``
    lists the allowed values of a string. Defaults must be immutable (use tuples).
    """
    return field(
        default=default,
        metadata={
            "doc": doc,
            "unit": unit,
            "min": min,
            "max": max,
            "choices": choices,
            "exclusive_min": exclusive_min,
        },
    )
