"""tiltcan: a precise, vibration-proof tilt angle from a pendulum encoder and a gyro, on CAN."""

__version__ = "0.2.0"
