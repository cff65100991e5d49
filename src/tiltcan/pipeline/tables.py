"""The pipeline's fixed tables, shared by the streaming :class:`~tiltcan.pipeline.Pipeline`
and the batch engine's plan (``tiltcan.offline.plan``). Plain data: importing it loads
neither the codec nor the estimators."""

from __future__ import annotations

from typing import Any, Iterable

# Output messages by group (name prefix), and the setting that may override their cycle time.
GROUP_OF_PREFIX = (
    ("TiltEstimate", "estimate_cycle_ms"),
    ("TiltAlgorithms", "algorithms_cycle_ms"),
    ("TiltDiag", "diag_cycle_ms"),
    ("TiltParams", "params_cycle_ms"),
)
# Which estimate each TiltAlgorithms signal carries.
ALGORITHM_SIGNALS = {
    "TiltAccel": "accel",
    "TiltPendulum": "pendulum",
    "TiltAlg1": "alg1",
    "TiltAlg2": "alg2",
    "TiltAlg3": "alg3",
    "TiltKalman": "kalman",
}
USED_INPUTS = frozenset({"pendulum", "gyro", "accel"})  # the pot is a reference only


def output_periods(messages: Iterable[Any], outputs: Any) -> dict[str, float]:
    """Seconds between sends per output message: the group's ``outputs.<group>_cycle_ms``
    when set (> 0), else the DBC's GenMsgCycleTime. ``messages``: anything with ``name`` and
    ``cycle_time`` (ms) -- cantools' messages or the generated wire table's."""
    from tiltcan.errors import DatabaseError

    periods = {}
    for message in messages:
        for prefix, key in GROUP_OF_PREFIX:
            if message.name.startswith(prefix):
                override = getattr(outputs, key)
                ms = override if override > 0 else message.cycle_time
                if not ms:
                    raise DatabaseError(f"DBC message {message.name} has no GenMsgCycleTime")
                periods[message.name] = ms / 1000.0
    return periods
