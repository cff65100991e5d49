"""Settings of live supervision (TOML table ``[supervision]``, eq. 29-30)."""

from dataclasses import field, fields

from tiltcan.errors import ConfigError
from tiltcan.schema import setting, settings_dataclass

# The parameters supervision may adapt, by group: Algorithm 3's K, L, M, N (eq. 30) and
# the gyro-driven pendulum model's damping, inertia and lever (estimation.pendulum).
ALG3_PARAMS = ("k", "l", "m", "n")
MODEL_PARAMS = ("damping", "inertia", "lever")
GROUPS = ("alg3", "model")


@settings_dataclass
class SupervisionBounds:
    """The box every supervised parameter must stay in; an update leaving it is rejected."""

    k_min: float = setting(-0.5, unit="s", min=-8.0, max=8.0, doc="lowest Algorithm 3 K")
    k_max: float = setting(0.5, unit="s", min=-8.0, max=8.0, doc="highest Algorithm 3 K")
    l_min: float = setting(-0.1, unit="s^2", min=-8.0, max=8.0, doc="lowest Algorithm 3 L")
    l_max: float = setting(0.1, unit="s^2", min=-8.0, max=8.0, doc="highest Algorithm 3 L")
    m_min: float = setting(-0.1, unit="s^2", min=-8.0, max=8.0, doc="lowest Algorithm 3 M")
    m_max: float = setting(0.1, unit="s^2", min=-8.0, max=8.0, doc="highest Algorithm 3 M")
    n_min: float = setting(-0.2, unit="s", min=-8.0, max=8.0, doc="lowest Algorithm 3 N")
    n_max: float = setting(0.2, unit="s", min=-8.0, max=8.0, doc="highest Algorithm 3 N")
    damping_min: float = setting(0.001, unit="s", min=0.0, max=10.0, doc="lowest model damping")
    damping_max: float = setting(0.5, unit="s", min=0.0, max=10.0, doc="highest model damping")
    inertia_min: float = setting(0.0005, unit="s^2", min=0.0, max=10.0, doc="lowest model inertia")
    inertia_max: float = setting(0.1, unit="s^2", min=0.0, max=10.0, doc="highest model inertia")
    lever_min: float = setting(0.0, unit="s^2", min=0.0, max=10.0, doc="lowest model lever")
    lever_max: float = setting(0.05, unit="s^2", min=0.0, max=10.0, doc="highest model lever")

    def __post_init__(self) -> None:
        for name in (*ALG3_PARAMS, *MODEL_PARAMS):
            lo, hi = getattr(self, f"{name}_min"), getattr(self, f"{name}_max")
            if not lo < hi:
                raise ConfigError(
                    f"'supervision.bounds.{name}_min' ({lo}) must be below 'supervision.bounds.{name}_max' ({hi})"
                )

    def of(self, name: str) -> tuple[float, float]:
        return getattr(self, f"{name}_min"), getattr(self, f"{name}_max")


@settings_dataclass
class SupervisionSettings:
    enabled: bool = setting(
        False,
        doc="adapt the parameters live by minimising eq. 29, RMS(theta_dot_est - bias-corrected gyro); "
            "off by default: a vehicle's own motion decides what is observable (docs/estimators.md)",
    )
    interval_s: float = setting(5.0, unit="s", min=0.5, max=3600.0, doc="one update every this long")
    window_s: float = setting(
        10.0, unit="s", min=1.0, max=600.0,
        doc="the update fits over this much of the latest samples; the guard scores it on the next "
            "interval's samples (fresh data it was not fitted on)",
    )
    apply_after_s: float = setting(
        2.0, unit="s", min=0.0, max=3600.0,
        doc="an update takes effect at the first tick this long after its window ends at which its "
            "slices are done, in run and process alike",
    )
    warmup_s: float = setting(
        1.5, unit="s", min=0.0, max=60.0,
        doc="start of the window the model's cost skips while its replay forgets its start state",
    )
    residual_hz: float = setting(
        5.0, unit="Hz", min=0.1, max=200.0,
        doc="zero-phase low-pass of the eq. 29 residual (same minimiser; the encoder's differentiated "
            "quantisation and the vibration removed)",
    )
    min_rate_dps: float = setting(
        2.0, unit="deg/s", min=0.0, max=1000.0,
        doc="no update while the window's gyro rate RMS is below this: a still body observes nothing",
    )
    min_gain: float = setting(
        0.02, unit="", min=0.0, max=0.9,
        doc="the guard accepts a candidate only if it lowers eq. 29 on fresh data by this fraction "
            "(smaller differences are within the cost's noise)",
    )
    fit_alg3: bool = setting(True, doc="adapt Algorithm 3's K, L, M, N (eq. 30)")
    fit_model: bool = setting(True, doc="adapt estimation.pendulum damping and inertia (the gyro-driven model)")
    fit_lever: bool = setting(True, doc="adapt estimation.pendulum lever too (needs angular acceleration)")
    slice_samples: int = setting(
        20000, unit="", min=1, max=10_000_000,
        doc="work per output tick: the update's cost rows over at most this many window samples "
            "(rows x pendulum samples, at least one row), run after the tick's frames are sent; "
            "counted in work, not time, so run and process give the same outputs",
    )
    max_iterations: int = setting(20, unit="", min=1, max=200, doc="optimiser iterations per update")
    bounds: SupervisionBounds = field(default_factory=SupervisionBounds)

    def __post_init__(self) -> None:
        if self.apply_after_s >= self.interval_s:
            raise ConfigError(
                f"'supervision.apply_after_s' ({self.apply_after_s}) must be below 'supervision.interval_s' "
                f"({self.interval_s})"
            )
        if self.warmup_s >= self.window_s:
            raise ConfigError(
                f"'supervision.warmup_s' ({self.warmup_s}) must be below 'supervision.window_s' ({self.window_s})"
            )


def bound_fields() -> list[str]:
    return [f.name for f in fields(SupervisionBounds)]
