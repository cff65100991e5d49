"""The exception hierarchy. Every error a user can cause derives from TiltcanError.

The CLI prints a TiltcanError as one line (never a traceback) and exits non-zero.
"""


class TiltcanError(Exception):
    """Base of every error tiltcan reports to its user."""


class ConfigError(TiltcanError):
    """A configuration or parameter file, or a command-line override, is invalid."""


class DatabaseError(TiltcanError):
    """The DBC file is missing, unreadable or lacks a contract message or signal."""


class FrameError(TiltcanError):
    """One input frame cannot be used (unknown ID, wrong DLC, undecodable, bad value).

    Raised by the wire layer and counted by the pipeline; never fatal.
    """

    def __init__(self, reason: str, arbitration_id: int | None = None) -> None:
        self.reason = reason
        self.arbitration_id = arbitration_id
        where = f"frame 0x{arbitration_id:03X}: " if arbitration_id is not None else ""
        super().__init__(f"{where}{reason}")


class LogFormatError(TiltcanError):
    """A CAN log file is missing, unreadable or of an unknown format."""


class BusError(TiltcanError):
    """The CAN bus cannot be opened or used."""


class SimulationError(TiltcanError):
    """A simulation scenario or rig description is invalid."""
