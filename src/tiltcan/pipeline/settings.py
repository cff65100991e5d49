"""Settings of the pipeline (TOML tables ``[inputs.*]`` and ``[outputs]``)."""

from dataclasses import dataclass, field

from tiltcan.schema import setting


@dataclass(frozen=True)
class InputSettings:
    e2e: bool = setting(True, doc="check E2E CRC and counter (off for sensors that do not send E2E)")
    deadline_s: float = setting(
        0.0, unit="s", min=0.0, max=60.0,
        doc="input counts as missing after this long without a frame; 0 = 3 x the observed period",
    )


def _input(e2e: bool = True) -> InputSettings:
    return InputSettings(e2e=e2e)


@dataclass(frozen=True)
class InputsSettings:
    pendulum: InputSettings = field(default_factory=_input)
    gyro: InputSettings = field(default_factory=_input)
    accel: InputSettings = field(default_factory=_input)
    pot: InputSettings = field(default_factory=_input)
    speed: InputSettings = field(default_factory=_input)  # VehicleSpeed (estimation.turn)
    yaw: InputSettings = field(default_factory=_input)  # YawRate (estimation.turn)
    default_deadline_s: float = setting(
        0.1, unit="s", min=0.001, max=60.0,
        doc="deadline used while an input's period is not yet known (first frames)",
    )


@dataclass(frozen=True)
class OutputsSettings:
    estimate_cycle_ms: int = setting(0, unit="ms", min=0, max=10000, doc="TiltEstimate cycle; 0 = GenMsgCycleTime of the DBC")
    algorithms_cycle_ms: int = setting(0, unit="ms", min=0, max=10000, doc="TiltAlgorithms* cycle; 0 = DBC")
    diag_cycle_ms: int = setting(0, unit="ms", min=0, max=10000, doc="TiltDiag* cycle; 0 = DBC")
    params_cycle_ms: int = setting(0, unit="ms", min=0, max=10000, doc="TiltParams* cycle; 0 = DBC")
