"""The supervised parameters as a flat dict, to and from the estimation settings."""

from __future__ import annotations

import dataclasses

from tiltcan.estimation.settings import EstimationSettings
from tiltcan.supervision.settings import ALG3_PARAMS, MODEL_PARAMS

Params = dict[str, float]


def params_of(est: EstimationSettings) -> Params:
    """Algorithm 3's k, l, m, n and the pendulum model's damping, inertia, lever."""
    out = {n: float(getattr(est.alg3, n)) for n in ALG3_PARAMS}
    out.update({n: float(getattr(est.pendulum, n)) for n in MODEL_PARAMS})
    return out


def with_params(est: EstimationSettings, params: Params) -> EstimationSettings:
    a3 = {n: params[n] for n in ALG3_PARAMS if n in params}
    pm = {n: params[n] for n in MODEL_PARAMS if n in params}
    return dataclasses.replace(
        est, alg3=dataclasses.replace(est.alg3, **a3), pendulum=dataclasses.replace(est.pendulum, **pm)
    )
