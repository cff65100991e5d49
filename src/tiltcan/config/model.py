"""The whole settings tree: one frozen dataclass, each table owned by its subsystem."""

from dataclasses import field

from tiltcan.estimation.settings import EstimationSettings
from tiltcan.live.settings import BusSettings, DaemonSettings
from tiltcan.pipeline.settings import InputsSettings, OutputsSettings
from tiltcan.profiles.settings import ProfilesSettings
from tiltcan.schema import settings_dataclass
from tiltcan.supervision.settings import SupervisionSettings
from tiltcan.vehicle.settings import IdsSettings, VehicleSettings


@settings_dataclass
class Settings:
    bus: BusSettings = field(default_factory=BusSettings)
    daemon: DaemonSettings = field(default_factory=DaemonSettings)
    inputs: InputsSettings = field(default_factory=InputsSettings)
    outputs: OutputsSettings = field(default_factory=OutputsSettings)
    estimation: EstimationSettings = field(default_factory=EstimationSettings)
    supervision: SupervisionSettings = field(default_factory=SupervisionSettings)
    vehicle: VehicleSettings = field(default_factory=VehicleSettings)
    ids: IdsSettings = field(default_factory=IdsSettings)
    profiles: ProfilesSettings = field(default_factory=ProfilesSettings)  # issue 22: J1939, CANopen


# What a parameter file (calibrated parameters) may set, besides ``[meta]``.
PARAMS_TABLES = ("estimation.pendulum", "estimation.alg3", "estimation.differentiator", "estimation.mount_offset",
                 "estimation.kalman",
                 "estimation.accel",  # issue 10: calibrate --fit accel
                 "estimation.mounting")  # issue 24: calibrate --hinge
