"""Diagnostic counters since start; the wire saturates them, the counts here do not."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass
class Counters:
    frames_in: int = 0          # every frame fed
    inputs_used: int = 0        # input frames that reached the estimators
    e2e_errors: int = 0         # bad CRC, repeated or invalid counter
    frames_lost: int = 0        # missing by counter gaps
    invalid_frames: int = 0     # wrong DLC, undecodable, SNA, out of range, time going back
    ignored_frames: int = 0     # IDs that are not inputs (other nodes, our own outputs)
    bus_errors: int = 0         # CAN error frames
    tx_dropped: int = 0         # outputs dropped by a full transmit queue
    loop_overruns: int = 0      # late fixed-rate ticks
    frames_out: int = 0         # output frames produced
    input_checksum: int = 0     # input frames with a bad checksum (tiltcan's E2E CRC or the vehicle's own)
    input_counter: int = 0      # input frames with a frozen, jumping or invalid counter
    input_quality: int = 0      # vehicle input frames whose quality bit said invalid
    frames_shed: int = 0        # input frames the live loop had no budget for (oldest first), or the kernel dropped

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def saturate(value: int, bits: int) -> int:
    """``value`` limited to an unsigned field of ``bits`` bits."""
    return min(value, (1 << bits) - 1)
