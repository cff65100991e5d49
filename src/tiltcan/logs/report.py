"""What a run over a log did: the report both engines return (no python-can here)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ProcessReport:
    """What a run over a log did, for the closing summary."""

    frames_in: int = 0
    frames_out: int = 0
    first_time: float | None = None
    last_time: float | None = None
    counters: dict[str, int] = field(default_factory=dict)
    reasons: dict[str, int] = field(default_factory=dict)
