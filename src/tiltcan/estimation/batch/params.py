"""Parameter overrides for batch runs: one keyword per fitted setting."""

from __future__ import annotations

import dataclasses

from tiltcan.estimation.settings import EstimationSettings

# with_params keyword -> (settings table, field)
PARAMS: dict[str, tuple[str, str]] = {
    "damping": ("pendulum", "damping"),
    "inertia": ("pendulum", "inertia"),
    "lever": ("pendulum", "lever"),
    "k": ("alg3", "k"),
    "l": ("alg3", "l"),
    "m": ("alg3", "m"),
    "n": ("alg3", "n"),
    "window": ("differentiator", "window"),
    "prefilter_hz": ("differentiator", "prefilter_hz"),
    "prefilter_order": ("differentiator", "prefilter_order"),
    "gyro_noise": ("kalman", "gyro_noise"),
    "bias_walk": ("kalman", "bias_walk"),
    "measurement_noise": ("kalman", "measurement_noise"),
    "initial_bias": ("kalman", "initial_bias"),
    "update_hz": ("kalman", "update_hz"),
}


def with_params(settings: EstimationSettings, **params: float) -> EstimationSettings:
    """``settings`` with the named parameters replaced (keys of :data:`PARAMS`), unvalidated:
    a Newton step may probe outside the TOML bounds. Unknown names raise KeyError."""
    tables: dict[str, dict[str, float]] = {}
    for key, value in params.items():
        if key not in PARAMS:
            raise KeyError(f"unknown batch parameter {key!r} (known: {', '.join(PARAMS)})")
        table, name = PARAMS[key]
        tables.setdefault(table, {})[name] = value
    return dataclasses.replace(
        settings, **{t: dataclasses.replace(getattr(settings, t), **kv) for t, kv in tables.items()}
    )
