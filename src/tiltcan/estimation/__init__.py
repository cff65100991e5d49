"""Tilt estimators on plain timestamped floats (s, deg, deg/s, m/s^2); no CAN here.

See ``docs/estimators.md`` for the maths, the sign conventions and the measured errors.

The bank (and with it filterpy and scipy) is imported on first use, so that reading
the settings (``tiltcan.estimation.settings``, which the configuration needs) stays cheap.
"""

from typing import Any

from tiltcan.estimation.settings import ESTIMATORS, MEASUREMENTS, EstimationSettings

__all__ = ["ESTIMATORS", "MEASUREMENTS", "REQUIRES", "EstimationSettings", "Estimates", "EstimatorBank", "requires"]

_FROM_BANK = ("REQUIRES", "Estimates", "EstimatorBank", "requires")


def __getattr__(name: str) -> Any:
    if name in _FROM_BANK:
        from tiltcan.estimation import bank

        return getattr(bank, name)
    raise AttributeError(f"module 'tiltcan.estimation' has no attribute {name!r}")
