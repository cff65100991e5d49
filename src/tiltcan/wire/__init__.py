"""The CAN layer: the DBC, E2E Profile 1 and alive counters. Knows nothing of pendulums."""

from tiltcan.wire.codec import Codec, Decoded, load_database

__all__ = ["Codec", "Decoded", "load_database"]
