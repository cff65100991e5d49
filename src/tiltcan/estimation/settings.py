"""Settings of the estimators (TOML table ``[estimation]``). Angles in the TOML are deg."""

from dataclasses import field

from tiltcan.schema import setting, settings_dataclass

ESTIMATORS = ("accel", "pendulum", "alg1", "alg2", "alg3", "kalman", "adaptive")
MEASUREMENTS = ("accel", "pendulum", "alg1", "alg2", "alg3", "model")
KALMAN_ENGINES = ("floats", "filterpy")


@settings_dataclass
class PendulumSettings:
    """The pendulum's normalised parameters (eq. 20-22): C and I_p divided by m g l_p."""

    damping: float = setting(0.02, unit="s", min=0.0, max=10.0, doc="C / (m g l_p), viscous damping")
    inertia: float = setting(0.006, unit="s^2", min=0.0, max=10.0, doc="I_p / (m g l_p), inertia about P2")
    lever: float = setting(
        0.0, unit="s^2", min=0.0, max=10.0,
        doc="l12 / g: height of the pendulum pivot P2 above the tilt axis P1 over g; the pivot's "
            "tangential acceleration l12 theta_dd swings the pendulum (absent from eq. 18). "
            "Used by the gyro-driven pendulum model only; 0 = eq. 18 as printed",
    )


@settings_dataclass
class DifferentiatorSettings:
    window: int = setting(16, unit="samples", min=2, max=256, doc="w of eq. 22; window of the causal differentiators")
    prefilter_hz: float = setting(6.0, unit="Hz", min=0.0, max=1000.0, doc="low-pass before differentiating; 0 = off")
    prefilter_order: int = setting(
        2, unit="", min=1, max=4,
        doc="number of cascaded first-order sections of the prefilter (each exact per actual dt)",
    )


@settings_dataclass
class Alg3Settings:
    """Algorithm 3 (eq. 30) parameters; fixed until live supervision updates them."""

    k: float = setting(0.02, unit="s", min=-8.0, max=8.0, doc="K: coefficient of phi_dot inside asin")
    l: float = setting(0.006, unit="s^2", min=-8.0, max=8.0, doc="L: coefficient of phi_ddot inside asin")
    m: float = setting(-0.006, unit="s^2", min=-8.0, max=8.0, doc="M: coefficient of G_d inside asin")
    n: float = setting(0.0, unit="s", min=-8.0, max=8.0, doc="N: coefficient of the gyro rate outside asin")


@settings_dataclass
class KalmanSettings:
    measurement: str = setting("model", choices=MEASUREMENTS, doc="measurement fused with the gyro (eq. 8-11)")
    gyro_noise: float = setting(0.05, unit="deg/s/sqrt(Hz)", min=0.0, exclusive_min=True, max=100.0, doc="gyro white-noise density")
    bias_walk: float = setting(0.002, unit="deg/s/sqrt(s)", min=0.0, max=10.0, doc="gyro bias random walk")
    measurement_noise: float = setting(0.5, unit="deg", min=0.0, exclusive_min=True, max=90.0, doc="measurement noise (1 sigma)")
    initial_bias: float = setting(
        2.0, unit="deg/s", min=0.0, exclusive_min=True, max=100.0,
        doc="1-sigma uncertainty of the gyro bias at start (the bias starts at 0)",
    )
    engine: str = setting(
        "floats", choices=KALMAN_ENGINES,
        doc="floats: the 2-state equations in plain floats (the live default); filterpy: the same filter run "
            "by filterpy's KalmanFilter, the reference (same x and P to 1e-9, ~20x the CPU per step)",
    )
    update_hz: float = setting(
        50.0, unit="Hz", min=0.0, max=10000.0,
        doc="at most this many measurement updates per second (the gyro is integrated exactly "
            "in between); 0 = update on every measurement sample",
    )


@settings_dataclass
class AdaptiveSettings:
    """The ``adaptive`` estimator (issue 10): model measurement, innovation-adaptive R."""

    gyro_noise: float = setting(0.05, unit="deg/s/sqrt(Hz)", min=0.0, exclusive_min=True, max=100.0, doc="gyro white-noise density")
    bias_walk: float = setting(0.002, unit="deg/s/sqrt(s)", min=0.0, max=10.0, doc="gyro bias random walk")
    r_min: float = setting(0.1, unit="deg", min=0.0, exclusive_min=True, max=90.0, doc="smallest measurement noise (1 sigma)")
    r_max: float = setting(5.0, unit="deg", min=0.0, exclusive_min=True, max=90.0, doc="largest measurement noise (1 sigma)")
    gain: float = setting(25.0, unit="", min=0.0, max=1e6, doc="R = gain * innovation power, clipped to [r_min^2, r_max^2]")
    innovation_tau: float = setting(1.0, unit="s", min=0.001, max=600.0, doc="time constant of the innovation power")
    update_hz: float = setting(50.0, unit="Hz", min=0.1, max=10000.0, doc="at most this many measurement updates per second")
    initial_bias: float = setting(2.0, unit="deg/s", min=0.0, exclusive_min=True, max=100.0, doc="1-sigma gyro bias at start")
    nonlinear: bool = setting(True, doc="the pendulum model without linearising in psi (large swings)")


@settings_dataclass
class OutputFilterSettings:
    enabled: bool = setting(False, doc="apply the paper's FIR low-pass to every angle output")
    taps: int = setting(51, unit="taps", min=3, max=511, doc="FIR length (the paper: 50th order = 51 taps)")
    cutoff_hz: float = setting(20.0, unit="Hz", min=0.1, max=500.0, doc="FIR cut-off")
    rate_hz: float = setting(1000.0, unit="Hz", min=10.0, max=10000.0, doc="rate the FIR runs at (inputs resampled)")


@settings_dataclass
class TurnSettings:
    """Turn compensation by VehicleSpeed x YawRate (docs/physics.md, "On a moving vehicle")."""

    enabled: bool | str = setting(
        "auto", choices=("auto",),
        doc="correct the apparent vertical the pendulum, the accelerometer and every estimator see in a "
            "turn by the centripetal term v r of VehicleSpeed x YawRate. auto: on once either input has "
            "been received (ACTIVE while both are fresh and plausible, else NO_INPUTS), OFF and exactly "
            "the pendulum-only behaviour while neither ever was (a rig); true: expected from the start "
            "(NO_INPUTS until they come); false = OFF, the inputs ignored (DiagTurnCompensation OFF)",
    )

    @property
    def on(self) -> bool:
        """Compensation may run (``auto`` or true)."""
        return self.enabled is not False

    @property
    def auto(self) -> bool:
        return self.enabled == "auto"
    speed_lag_s: float = setting(
        0.01, unit="s", min=0.0, max=1.0,
        doc="lag of the speed signal behind the wheel (averaging, filtering, latency); the speed is "
            "extrapolated over it with its own slope (0.01 = half the period of a 50 Hz wheel speed)",
    )
    stale_s: float = setting(
        0.1, unit="s", min=0.005, max=10.0,
        doc="a speed or yaw-rate sample older than this is stale: compensation off (NO_INPUTS)",
    )
    moving_speed: float = setting(
        1.0, unit="m/s", min=0.0, max=100.0,
        doc="without compensation TiltStatus is DEGRADED while the speed last seen is above this "
            "(OK when known to be below it: stationary)",
    )
    max_lateral_accel: float = setting(
        12.0, unit="m/s^2", min=0.1, max=100.0,
        doc="a centripetal v r above this is implausible (beyond tyre grip): compensation off, counted",
    )
    max_speed_rate: float = setting(
        15.0, unit="m/s^2", min=0.1, max=1000.0,
        doc="a wheel speed changing faster than this is a slipping or locking wheel: compensation off "
            "for hold_s, counted",
    )
    yaw_full_scale: float = setting(
        245.0, unit="deg/s", min=1.0, max=1000.0,
        doc="a yaw rate at or beyond this is a saturated (spinning) gyro: compensation off, counted",
    )
    max_force_mismatch: float = setting(
        0.25, unit="m/s^2", min=0.0, max=100.0,
        doc="the accelerometer's mean specific force |f| must agree with sqrt(g^2 + (v r)^2) to this "
            "(2 s means, g as measured on the straights, for 0.5 s; catches a speed or yaw rate wrong "
            "by a scale, e.g. a slipping wheel); 0 = no check",
    )
    hold_s: float = setting(
        1.0, unit="s", min=0.0, max=60.0,
        doc="after an implausible sample compensation stays off this long",
    )


@settings_dataclass
class AccelSettings:
    """The accelerometer's calibration (``tiltcan calibrate --fit accel``: still holds at several
    angles against PotAngle) and its noise, used by ``adaptive``'s still fusion (issue 10)."""

    offset_x: float = setting(0.0, unit="m/s^2", min=-5.0, max=5.0, doc="AccelX offset, subtracted before use")
    offset_y: float = setting(0.0, unit="m/s^2", min=-5.0, max=5.0, doc="AccelY offset, subtracted before use")
    noise_density: float = setting(
        0.0015, unit="m/s^2/sqrt(Hz)", min=0.0, exclusive_min=True, max=10.0,
        doc="white-noise density of each axis (the data sheet's, ~150 ug/sqrt(Hz))",
    )
    offset_x_sigma: float = setting(
        0.05, unit="m/s^2", min=0.0, exclusive_min=True, max=5.0,
        doc="1-sigma uncertainty of offset_x (the calibration's standard error)",
    )
    offset_y_sigma: float = setting(
        0.05, unit="m/s^2", min=0.0, exclusive_min=True, max=5.0,
        doc="1-sigma uncertainty of offset_y (the calibration's standard error)",
    )
    calibrated: bool = setting(
        False, doc="the offsets come from a calibration; false = unknown offsets: the still fusion "
                   "does not use the accelerometer (its raw offset is worse than the pendulum)",
    )


@settings_dataclass
class StillSettings:
    """``adaptive``'s still fusion (issue 10): while the body is still, average the calibrated
    accelerometer (and the filter's own estimate) over the whole still period."""

    enabled: bool = setting(True, doc="detect stillness and average over it (adaptive only)")
    block_s: float = setting(0.1, unit="s", min=0.01, max=2.0, doc="the detector's block length")
    rate_tol: float = setting(
        0.1, unit="deg/s", min=0.0, exclusive_min=True, max=10.0,
        doc="still: settle_blocks block-mean gyro rates agree to this and with the filter's bias; "
            "it stays still while each block's mean is within this of the still bias",
    )
    angle_tol: float = setting(
        0.01, unit="deg", min=0.0, exclusive_min=True, max=10.0,
        doc="still ends once the bias-corrected gyro has turned by more than this since the last still block",
    )
    settle_blocks: int = setting(5, unit="blocks", min=1, max=1000, doc="still blocks in a row before averaging starts")
    max_bias_sigma: float = setting(
        0.1, unit="deg/s", min=0.0, exclusive_min=True, max=10.0,
        doc="the filter's own estimate enters the still average once it knows the gyro bias to this (1 sigma)",
    )
    pendulum_floor: float = setting(
        0.025, unit="deg", min=0.0, exclusive_min=True, max=10.0,
        doc="error floor of the filter's own estimate when still: what averaging cannot remove when "
            "nothing dithers the encoder: its resolution / sqrt(12) (0.025 = 12 bits), and the friction "
            "dead band; reduced as vibration spreads the readings over several counts",
    )


@settings_dataclass
class MountingSettings:
    """3-D mounting errors compensated at the estimators' input (estimation/mounting.py; docs/physics.md
    M1-M4). Used only with the vehicle inputs (``estimation.turn.enabled``)."""

    yaw_crosstalk: float = setting(
        0.0, unit="deg/s per deg/s", min=-0.3, max=0.3,
        doc="c: the roll gyro's yaw cross-talk, G - c YawRate is what the estimators see "
            "(sin of the gyro's tilt toward the yaw axis: 0.0175 per deg); the start value of the "
            "online identification",
    )
    identify_crosstalk: bool = setting(
        False, doc="identify c online from turns (gyro against the pendulum + apparent vertical, 2 s windows); "
                   "off by default: the batch engine does not model the mounting stage yet, so with any of "
                   "this table's settings in use `process` runs the streaming pipeline (same bytes, slower)",
    )
    crosstalk_sigma: float = setting(
        0.0015, unit="deg/s per deg/s", min=0.0, exclusive_min=True, max=0.3,
        doc="the identified c replaces yaw_crosstalk once its 1-sigma uncertainty is below this "
            "(0.0015 = 0.03 deg/s at a 19 deg/s turn; after ~3 turns of 10 s)",
    )
    hinge_yaw: float = setting(
        0.0, unit="deg", min=-15.0, max=15.0,
        doc="the pendulum hinge's yaw off the roll axis (tiltcan calibrate --hinge LOG, on a log with "
            "stops): braking swings the pendulum by -atan(tan(hinge_yaw) (-v')/g), removed from it",
    )

    @property
    def active(self) -> bool:
        """Any correction configured: the bank runs the mounting stage (with the vehicle inputs)."""
        return self.identify_crosstalk or self.yaw_crosstalk != 0.0 or self.hinge_yaw != 0.0


@settings_dataclass
class EstimationSettings:
    primary: str = setting("adaptive", choices=ESTIMATORS, doc="estimator sent as TiltAngle")
    gap_s: float = setting(
        0.05, unit="s", min=0.001, max=60.0,
        doc="a sample later than this after the previous one of the same input restarts that "
            "input's prefilter and differentiators (nothing is differentiated across a gap)",
    )
    pendulum: PendulumSettings = field(default_factory=PendulumSettings)
    differentiator: DifferentiatorSettings = field(default_factory=DifferentiatorSettings)
    alg3: Alg3Settings = field(default_factory=Alg3Settings)
    kalman: KalmanSettings = field(default_factory=KalmanSettings)
    adaptive: AdaptiveSettings = field(default_factory=AdaptiveSettings)
    output_filter: OutputFilterSettings = field(default_factory=OutputFilterSettings)
    mount_offset: float = setting(
        0.0, unit="deg", min=-90.0, max=90.0,
        doc="mounting zero (tiltcan calibrate --zero): subtracted from every output angle",
    )
    turn: TurnSettings = field(default_factory=TurnSettings)
    accel: AccelSettings = field(default_factory=AccelSettings)
    still: StillSettings = field(default_factory=StillSettings)
    mounting: MountingSettings = field(default_factory=MountingSettings)
