"""DiagTurnCompensation and what it does to TiltStatus (the spec's optional inputs).

* ``estimation.turn.enabled`` false: OFF; VehicleSpeed and YawRate, if sent, are decoded
  and counted but used by nothing; the status is exactly the pendulum-only one.
* ``auto`` (the default): OFF, exactly as false, while neither input has ever been received
  (the bank makes its compensator at the first one); from then on as true.
* enabled, both inputs within their deadlines and plausible: ACTIVE.
* enabled, either missing, stale or implausible: NO_INPUTS; TiltAngle is then against the
  apparent vertical, so TiltStatus is DEGRADED while the vehicle may be moving (speed
  last seen above ``moving_speed``, or never seen) and stays OK when it is known to stand.
"""

from __future__ import annotations

from tiltcan.estimation.settings import TurnSettings
from tiltcan.estimation.turn import TurnCompensation
from tiltcan.wire.contract import TURN_COMPENSATION

OFF, ACTIVE, NO_INPUTS = (TURN_COMPENSATION[k] for k in ("OFF", "ACTIVE", "NO_INPUTS"))
INPUTS = frozenset({"speed", "yaw"})


def turn_state(settings: TurnSettings, turn: TurnCompensation | None,
               missing: frozenset[str]) -> tuple[int, bool]:
    """(DiagTurnCompensation, whether TiltStatus must say DEGRADED)."""
    if not settings.on or turn is None:
        return OFF, False
    if turn.active and not (INPUTS & missing):
        return ACTIVE, False
    speed = turn.speed  # the last one received (nan: never)
    moving = not speed <= settings.moving_speed  # never seen: it may be moving
    return NO_INPUTS, moving


def reasons(turn: TurnCompensation | None) -> dict[str, int]:
    """Implausible samples by kind, for the pipeline's report of rejections."""
    if turn is None:
        return {}
    return {f"turn compensation: {k}": n for k, n in turn.counts.items() if n}


__all__ = ["ACTIVE", "INPUTS", "NO_INPUTS", "OFF", "reasons", "turn_state"]
