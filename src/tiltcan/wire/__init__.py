"""The CAN layer: the DBC, E2E Profile 1 and alive counters. Knows nothing of pendulums.

``Codec`` and friends (and with them cantools and python-can) are imported on first
use: the batch engine reads the DBC's generated table (``tiltcan.wire.table``) and the
E2E helpers without either.
"""

from typing import Any

__all__ = ["Codec", "Decoded", "load_database"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from tiltcan.wire import codec

        return getattr(codec, name)
    raise AttributeError(f"module 'tiltcan.wire' has no attribute {name!r}")
