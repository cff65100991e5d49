"""Output profiles: tiltcan's own frames, a J1939 slope sensor, a CANopen CiA 410 inclinometer.

Fed by the pipeline's outputs (:class:`~tiltcan.profiles.view.TiltView`), never by the
estimators; each profile is sans-I/O: received frames in, frames to send out, with
their times, so ``run`` and ``process`` send the same frames.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from tiltcan.profiles.settings import ProfilesSettings
from tiltcan.profiles.view import MountControl, TiltView

if TYPE_CHECKING:  # python-can only where a profile sends: the batch path imports the settings only
    import can

__all__ = ["MountControl", "ProfileSet", "ProfilesSettings", "TiltView", "build"]


def _message(t: float, cid: int, data: bytes) -> "can.Message":
    import can

    return can.Message(timestamp=t, arbitration_id=cid, is_extended_id=cid > 0x7FF, data=data, dlc=len(data))


class ProfileSet:
    """The J1939 node and/or the CANopen device of one pipeline."""

    def __init__(self, settings: ProfilesSettings, mount: MountControl | None = None, store_path: Path | None = None) -> None:
        self.settings = settings
        self.j1939 = None
        self.canopen = None
        self.pending: list[can.Message] = []  # answers to received frames, not yet sent
        if settings.j1939.enabled:
            from tiltcan.profiles.j1939.node import J1939Node

            self.j1939 = J1939Node(settings.j1939, settings.axis)
        if settings.canopen.enabled:
            try:
                from tiltcan.profiles.canopen.device import CANopenDevice
            except ImportError as exc:
                from tiltcan.errors import ConfigError

                raise ConfigError("profiles.canopen.enabled needs the canopen package: "
                                  "pip install 'tiltcan[canopen]'") from exc

            self.canopen = CANopenDevice(settings.canopen, settings.axis, mount, store_path)

    @property
    def filters(self) -> list[dict]:
        """Kernel receive filters for the frames the profiles answer (added to the inputs')."""
        out: list[dict] = []
        if self.j1939 is not None:
            from tiltcan.profiles.j1939.node import FILTERS

            out += FILTERS
        if self.canopen is not None:
            out += [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in (0x000, 0x080, self.canopen.sdo_rx)]
        return out

    def wants(self, msg: can.Message) -> bool:
        return bool((self.j1939 is not None and self.j1939.wants(msg))
                    or (self.canopen is not None and self.canopen.wants(msg)))

    def on_frame(self, msg: can.Message) -> bool:
        """Take a received frame if a profile wants it (answers queue in :attr:`pending`)."""
        taken = False
        if self.j1939 is not None and self.j1939.wants(msg):
            self.pending += [_message(f.t, f.arbitration_id, f.data) for f in self.j1939.on_frame(msg)]
            taken = True
        if self.canopen is not None and self.canopen.wants(msg):
            self.canopen.on_frame(msg)
            self.pending += [_message(t, c, d) for t, c, d in self.canopen.take()]
            taken = True
        return taken

    def take_pending(self) -> list[can.Message]:
        out, self.pending = self.pending, []
        return out

    def next_due(self) -> float:
        t = math.inf
        if self.j1939 is not None:
            t = min(t, self.j1939.next_due())
        if self.canopen is not None:
            t = min(t, self.canopen.next_due())
        return t

    def poll(self, view: TiltView) -> list[can.Message]:
        """The frames due at ``view.t`` (answers first), in send order."""
        out = self.take_pending()
        if self.j1939 is not None:
            out += [_message(f.t, f.arbitration_id, f.data) for f in self.j1939.poll(view)]
        if self.canopen is not None:
            self.canopen.poll(view)
            out += [_message(t, c, d) for t, c, d in self.canopen.take()]
        return out


def build(settings: ProfilesSettings, mount: MountControl | None = None, store_path: Path | None = None) -> ProfileSet | None:
    """None when only tiltcan's own frames are enabled (the pipeline then runs as before)."""
    if not (settings.j1939.enabled or settings.canopen.enabled):
        return None
    return ProfileSet(settings, mount, store_path)
