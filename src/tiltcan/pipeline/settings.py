"""Settings of the pipeline (TOML tables ``[inputs.*]`` and ``[outputs]``)."""

from dataclasses import field

from tiltcan.schema import setting, settings_dataclass

# Units an input map may state (README); "" = the DBC's unit string.
UNITS = ("", "km/h", "mph", "m/s", "deg/s", "rad/s", "g", "m/s^2", "deg", "rad")


@settings_dataclass
class InputSettings:
    e2e: bool = setting(True, doc="check E2E CRC and counter (off for sensors that do not send E2E)")
    deadline_s: float = setting(
        0.0, unit="s", min=0.0, max=60.0,
        doc="input counts as missing after this long without a frame; 0 = 3 x the observed period",
    )
    # The input map (README, "Inputs from your vehicle's DBC"): where this role's values come from.
    message: str = setting(
        "", doc='vehicle message carrying this input: a name or an ID ("0x101") of [vehicle] dbc; '
                'a J1939 (29-bit) message matches on its PGN whatever the priority and source address; '
                '"" = tiltcan\'s own frame for the role')
    signal: str = setting("", doc='signal of the value ("" = tiltcan\'s own; for accel: the x axis)')
    signal_y: str = setting("", doc='accel only: signal of the y axis ("" = tiltcan\'s own)')
    unit: str = setting(
        "", doc='unit of the signal\'s physical value; "" = from the DBC\'s unit string where it is unambiguous',
        choices=UNITS)
    scale: float = setting(1.0, min=-1e6, max=1e6, doc="factor applied after the unit conversion")
    offset: float = setting(0.0, min=-1e6, max=1e6, doc="added after scale, in the role's unit (deg, deg/s, m/s^2, m/s)")
    sign: int = setting(1, choices=(1, -1), doc="1, or -1 when the vehicle's sign convention is the opposite of the spec's")
    direction: str = setting("", doc='direction-flag signal for DBCs that split magnitude and sign ("" = none)')
    direction_negative: int = setting(1, min=0, max=2**32, doc="raw value of the direction flag that means negative")
    quality: str = setting("", doc='quality / validity bit signal ("" = none)')
    quality_valid: int = setting(1, min=0, max=2**32, doc="raw value of the quality signal that means valid")
    invalid_raw: tuple[int, ...] = setting((), doc="raw values of the signal that mean invalid (e.g. [65535])")
    invalid_above_raw: int = setting(
        -1, min=-1, max=2**32, doc="raw values of the signal above this are invalid (J1939: 64255, 0xFAFF); -1 = none")
    check: str = setting(
        "auto", choices=("auto", "e2e", "vehicle", "counter", "none"),
        doc="integrity check: e2e (tiltcan's E2E Profile 1), vehicle (the message's own counter and checksum, "
            "by opendbc), counter (counter only), none; auto = e2e on tiltcan's frames (unless e2e = false), "
            "vehicle where opendbc knows the message's checksum, else counter where it has one, else none")
    counter: str = setting("", doc='counter signal for check = counter/vehicle ("" = the message\'s COUNTER or *Counter)')
    source_address: int = setting(-1, min=-1, max=255, doc="J1939 only: accept only this source address (-1 = any)")


def _input(e2e: bool = True) -> InputSettings:
    return InputSettings(e2e=e2e)


@settings_dataclass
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


@settings_dataclass
class OutputsSettings:
    estimate_cycle_ms: int = setting(0, unit="ms", min=0, max=10000, doc="TiltEstimate cycle; 0 = GenMsgCycleTime of the DBC")
    algorithms_cycle_ms: int = setting(0, unit="ms", min=0, max=10000, doc="TiltAlgorithms* cycle; 0 = DBC")
    diag_cycle_ms: int = setting(0, unit="ms", min=0, max=10000, doc="TiltDiag* cycle; 0 = DBC")
    params_cycle_ms: int = setting(0, unit="ms", min=0, max=10000, doc="TiltParams* cycle; 0 = DBC")
