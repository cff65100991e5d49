"""The names the wire contract (shared/spec/can-interface.md) fixes.

Messages the spec allows to be split over several frames are listed by their stem;
the DBC may carry them as ``<stem>A``, ``<stem>B``, ... .
"""

INPUT_MESSAGES: dict[str, tuple[str, ...]] = {
    "PendulumAngle": ("PendulumAngle",),
    "GyroRate": ("GyroRate",),
    "AccelXY": ("AccelX", "AccelY"),
    "PotAngle": ("PotAngle",),
    "VehicleSpeed": ("VehicleSpeed",),
    "YawRate": ("YawRate",),
}

OUTPUT_MESSAGES: dict[str, tuple[str, ...]] = {
    "TiltEstimate": ("TiltAngle", "TiltRate", "TiltStatus"),
    "TiltAlgorithms": ("TiltAccel", "TiltPendulum", "TiltAlg1", "TiltAlg2", "TiltAlg3", "TiltKalman"),
    "TiltDiag": (
        "DiagPendulumTimeout", "DiagGyroTimeout", "DiagAccelTimeout", "DiagE2EErrors",
        "DiagFramesLost", "DiagAsinSaturated", "DiagLoopOverrun", "DiagGyroBias",
        "DiagTurnCompensation",
    ),
    "TiltParams": ("ParamK", "ParamL", "ParamM", "ParamN", "SupervisionCost"),
}

SPLITTABLE = frozenset({"TiltAlgorithms", "TiltDiag", "TiltParams"})

TILT_STATUS = {"OK": 0, "DEGRADED": 1, "INVALID": 2, "INIT": 3}

TURN_COMPENSATION = {"OFF": 0, "ACTIVE": 1, "NO_INPUTS": 2}

SNA = "SNA"  # the value-table name of "signal not available"
