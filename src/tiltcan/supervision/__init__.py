"""Live supervision (paper section IV.C-D, eq. 29-30): the parameters adapted on the vehicle
against the gyro. Maths in :mod:`.cost` and :mod:`.update`, scheduling in :mod:`.supervisor`,
persistence in :mod:`.state`. See docs/estimators.md, "Live supervision"."""

from tiltcan.supervision.settings import SupervisionBounds, SupervisionSettings

__all__ = ["SupervisionBounds", "SupervisionSettings"]
