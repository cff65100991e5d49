"""Settings of the vehicle side: the vehicle's DBC (``[vehicle]``) and tiltcan's own IDs (``[ids]``).

The per-role input map (which message and signal each input comes from) lives in each
``[inputs.<role>]`` table (:class:`tiltcan.pipeline.settings.InputSettings`).
"""

from tiltcan.schema import setting, settings_dataclass

_ID = dict(unit="", min=0, max=0x7FF)


@settings_dataclass
class VehicleSettings:
    """The vehicle's own DBC, which input roles may be mapped to (``[inputs.<role>] message``)."""

    dbc: str = setting(
        "", doc='the vehicle\'s DBC: a path, "opendbc:NAME" for a DBC shipped by the opendbc package '
                '(pip install tiltcan[vehicle]), or "tiltcan:NAME" for one shipped with tiltcan '
                '(j1939_chassis.dbc); "" = none (inputs from tiltcan\'s own frames)')


def _id(doc: str) -> int:
    return setting(0, doc=doc + "; 0 = the DBC's", **_ID)  # type: ignore[arg-type]


@settings_dataclass
class IdsSettings:
    """tiltcan's own 11-bit CAN IDs, to move them off the vehicle's (checked against [vehicle] dbc)."""

    PendulumAngle: int = _id("input frame PendulumAngle")
    GyroRate: int = _id("input frame GyroRate")
    AccelXY: int = _id("input frame AccelXY")
    PotAngle: int = _id("input frame PotAngle")
    VehicleSpeed: int = _id("input frame VehicleSpeed")
    YawRate: int = _id("input frame YawRate")
    TiltEstimate: int = _id("output TiltEstimate")
    TiltAlgorithmsA: int = _id("output TiltAlgorithmsA")
    TiltAlgorithmsB: int = _id("output TiltAlgorithmsB")
    TiltAlgorithmsC: int = _id("output TiltAlgorithmsC")
    TiltDiagA: int = _id("output TiltDiagA")
    TiltDiagB: int = _id("output TiltDiagB")
    TiltDiagC: int = _id("output TiltDiagC")
    TiltDiagD: int = _id("output TiltDiagD")
    TiltParamsA: int = _id("output TiltParamsA")
    TiltParamsB: int = _id("output TiltParamsB")
    TiltParamsC: int = _id("output TiltParamsC")

    def moved(self) -> dict[str, int]:
        """The IDs set (message name -> ID), the others staying the DBC's."""
        return {name: value for name, value in vars(self).items() if value}
