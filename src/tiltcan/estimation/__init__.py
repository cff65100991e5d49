"""Tilt estimators on plain timestamped floats (s, deg, deg/s, m/s^2); no CAN here.

See ``docs/estimators.md`` for the maths, the sign conventions and the measured errors.
"""

from tiltcan.estimation.bank import REQUIRES, Estimates, EstimatorBank, requires
from tiltcan.estimation.settings import ESTIMATORS, MEASUREMENTS, EstimationSettings

__all__ = ["ESTIMATORS", "MEASUREMENTS", "REQUIRES", "EstimationSettings", "Estimates", "EstimatorBank", "requires"]
