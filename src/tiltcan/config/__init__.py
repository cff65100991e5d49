"""Configuration: one layered merge into a frozen, validated :class:`Settings`."""

from tiltcan.config.loader import describe, load_settings
from tiltcan.config.model import Settings

__all__ = ["Settings", "describe", "load_settings"]
