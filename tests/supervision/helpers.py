"""Windows of the live estimator's signals recorded from the simulator (the rig's physics
is tiltcan.sim's, independent of the supervision code)."""

from __future__ import annotations

import dataclasses

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.settings import Alg3Settings, PendulumSettings
from tiltcan.supervision.window import Recorder, Window


def rig_params(result) -> dict[str, float]:
    """The rig's true normalised parameters (the `simulate --rig` truth), Algorithm 3's
    from the physics (K = damping, L = inertia, M = lever - inertia, N = 0)."""
    p = result.rig.normalised()
    lever = result.rig.l12 / result.rig.gravity
    return {"damping": p["damping"], "inertia": p["inertia"], "lever": lever,
            "k": p["damping"], "l": p["inertia"], "m": lever - p["inertia"], "n": 0.0}


def settings_with(params: dict[str, float], base: EstimationSettings | None = None) -> EstimationSettings:
    base = base or EstimationSettings()
    return dataclasses.replace(
        base,
        pendulum=PendulumSettings(damping=params["damping"], inertia=params["inertia"], lever=params["lever"]),
        alg3=Alg3Settings(k=params["k"], l=params["l"], m=params["m"], n=params["n"]),
    )


def feed(bank: EstimatorBank, result) -> None:
    events = [(t, 0, v, 0.0) for t, v in zip(result.pendulum_t.tolist(), result.pendulum_deg.tolist())]
    events += [(t, 1, v, 0.0) for t, v in zip(result.gyro_t.tolist(), result.gyro_dps.tolist())]
    events += [(t, 2, x, y) for t, x, y in zip(result.accel_t.tolist(), result.accel_x.tolist(), result.accel_y.tolist())]
    events.sort(key=lambda e: (e[0], e[1]))
    for t, kind, a, b in events:
        if kind == 0:
            bank.on_pendulum(t, a)
        elif kind == 1:
            bank.on_gyro(t, a)
        else:
            bank.on_accel(t, a, b)


def record(result, params: dict[str, float], start: float, end: float) -> Window:
    bank = EstimatorBank(settings_with(params))
    bank.recorder = Recorder(1e9)
    feed(bank, result)
    return bank.recorder.snapshot(start, end)
