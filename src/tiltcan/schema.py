"""How a subsystem declares its settings.

Each subsystem owns a frozen dataclass of its settings; every field is declared with
:func:`setting`, which records the unit, the allowed range or choices and a one-line
description. :mod:`tiltcan.config` walks these dataclasses to merge the layers
(defaults < config file < params file < command line), to validate every value once,
and to name the offending key in its errors. Subsystems import nothing else from the
configuration machinery.
"""

from dataclasses import field
from typing import Any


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
