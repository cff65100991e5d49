"""Issue 9, acceptance 1: `calibrate` on three simulated rigs unlike the defaults.

The truth is each rig's file (tests/calibration/rigs/*.toml, read by `tiltcan simulate --rig`):
its normalised damping C/(m g l_p), inertia I_p/(m g l_p) and lever l12/g. Every rig has
Coulomb friction (absent from the estimators' model) and differs from the default rig
and from the shipped parameters by 30 % or more in damping, inertia and lever.
Everything runs through the CLI in-process: simulate -> calibrate -> --params -> process.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tiltcan.cli import main
from tiltcan.config import load_settings
from tiltcan.estimation.settings import PendulumSettings
from tiltcan.evaluation import decode_outputs, load_truth, score
from tiltcan.logs.formats import read_frames
from tiltcan.sim.logwriter import truth_path
from tiltcan.sim.rig import Rig, load_rig

RIGS_DIR = Path(__file__).parent / "rigs"
RIGS = ("heavy-damped", "light-long", "stiff-low")
FORMATS = {"heavy-damped": ".log", "light-long": ".asc", "stiff-low": ".blf"}  # any python-can format
TOLERANCE = {"none": 0.05, "idle": 0.15}
KEYS = ("damping", "inertia", "lever")


def _truth(rig: Rig) -> dict[str, float]:
    n = rig.normalised()
    return {"damping": n["damping"], "inertia": n["inertia"], "lever": rig.l12 / rig.gravity}


def _simulate(out: Path, rig: str, scenario: str, vibration: str, seed: int, seconds: float | None = None) -> Path:
    argv = ["simulate", "--scenario", scenario, "--vibration", vibration, "--seed", str(seed),
            "--rig", str(RIGS_DIR / f"{rig}.toml"), "-o", str(out), "--quiet"]
    if seconds is not None:
        argv += ["--seconds", str(seconds)]
    assert main(argv) == 0
    return out


@pytest.mark.parametrize("rig", RIGS)
def test_rigs_differ_from_the_defaults_by_30_percent(rig: str) -> None:
    r = load_rig(RIGS_DIR / f"{rig}.toml")
    assert r.coulomb > 0.0
    truth = _truth(r)
    default_rig = _truth(Rig())
    shipped = PendulumSettings()
    for key in KEYS:
        assert abs(truth[key] / default_rig[key] - 1.0) >= 0.30, key
        ship = getattr(shipped, key)
        assert ship == 0.0 or abs(truth[key] / ship - 1.0) >= 0.30, key


# calibrate fits the pendulum on the model the configured primary runs: kalman's linear
# one, or adaptive's nonlinear one (the stage pendulum-nonlinear); each path is checked
PRIMARIES = ("adaptive", "kalman")


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str, str], Path]:
    """(rig, vibration, primary) -> the params file calibrate wrote from a 10 s log."""
    tmp = tmp_path_factory.mktemp("cal")
    out = {}
    for rig in RIGS:
        for vib in TOLERANCE:
            log = _simulate(tmp / f"{rig}-{vib}{FORMATS[rig]}", rig, "calibration", vib, seed=1, seconds=10.0)
            for primary in PRIMARIES:
                params = tmp / f"{rig}-{vib}-{primary}.toml"
                argv = ["calibrate", str(log), "-o", str(params), "-q", "--set", f"estimation.primary={primary}"]
                assert main(argv) == 0
                out[(rig, vib, primary)] = params
    return out


@pytest.mark.slow
@pytest.mark.parametrize("primary", PRIMARIES)
@pytest.mark.parametrize("vibration", list(TOLERANCE))
@pytest.mark.parametrize("rig", RIGS)
def test_fitted_pendulum_is_within_tolerance_of_the_rig(calibrated, rig: str, vibration: str, primary: str) -> None:
    truth = _truth(load_rig(RIGS_DIR / f"{rig}.toml"))
    fitted = load_settings(params=calibrated[(rig, vibration, primary)]).estimation.pendulum  # accepted as written
    for key in KEYS:
        err = getattr(fitted, key) / truth[key] - 1.0
        assert abs(err) <= TOLERANCE[vibration], f"{rig} {vibration} {primary} {key}: {err:+.1%}"


@pytest.mark.slow
def test_nonlinear_refinement_removes_the_linear_fits_inertia_bias(calibrated) -> None:
    """light-long's calibration swing is large (zeta 0.058): the linear model's inertia absorbs
    sin psi ~ psi (+1.4 % noise-free, 2026-12-16); the refinement on adaptive's nonlinear model
    must land at least five times closer (measured 0.04 %)."""
    truth = _truth(load_rig(RIGS_DIR / "light-long.toml"))["inertia"]
    lin, nl = (load_settings(params=calibrated[("light-long", "none", p)]).estimation.pendulum.inertia
               for p in ("kalman", "adaptive"))
    assert abs(nl / truth - 1.0) <= 0.2 * abs(lin / truth - 1.0), (lin / truth - 1.0, nl / truth - 1.0)


def _true_params(tmp: Path, rig: str) -> Path:
    path = tmp / f"{rig}-true.toml"
    path.write_text(load_rig(RIGS_DIR / f"{rig}.toml").params_toml())
    return path


def _tilt_rms(tmp: Path, log: Path, params: Path, primary: str | None = None) -> float:
    """TiltAngle's RMS error on ``log`` with ``params`` (and ``primary``; None: the default's)."""
    out = tmp / f"{log.stem}-{params.stem}-{primary or 'default'}-out.log"
    argv = ["process", str(log), "-o", str(out), "--params", str(params), "-q"]
    if primary is not None:
        argv += ["--set", f"estimation.primary={primary}"]
    assert main(argv) == 0
    series, bad = decode_outputs(read_frames(out))
    assert bad == 0
    truth = load_truth(truth_path(log))
    (s,) = score(series, truth, signals=["TiltAngle"])
    assert s.coverage > 0.95
    return s.rms


@pytest.mark.slow
@pytest.mark.parametrize("primary", PRIMARIES)
@pytest.mark.parametrize("rig", RIGS)
def test_tilt_after_calibration_is_within_10_percent_of_the_true_parameters(calibrated, tmp_path, rig: str,
                                                                            primary: str) -> None:
    """Fresh scenarios (other motions and seeds than the calibration log): TiltAngle's RMS
    with the idle-vibration calibration vs with the rig's exact parameters; for adaptive (issue
    10's primary) and for the Kalman filter, each calibrated with that primary."""
    true = _true_params(tmp_path, rig)
    for scenario, vib, seed in (("sigmoid-idle", "idle", 11), ("steps", "idle", 12)):
        log = _simulate(tmp_path / f"{rig}-{scenario}.log", rig, scenario, vib, seed, seconds=8.0)
        cal = _tilt_rms(tmp_path, log, calibrated[(rig, "idle", primary)], primary)
        ref = _tilt_rms(tmp_path, log, true, primary)
        print(f"{rig} {scenario}: TiltAngle RMS calibrated {cal:.4f}, true {ref:.4f} deg")
        assert cal <= 1.10 * ref, f"{rig} {scenario}: TiltAngle RMS {cal:.4f} vs {ref:.4f} deg with the truth"


def test_params_file_records_provenance(calibrated) -> None:
    import hashlib
    import tomllib

    params = calibrated[("stiff-low", "none", "kalman")]
    doc = tomllib.loads(params.read_text())
    meta = doc["meta"]
    log = params.parent / "stiff-low-none.blf"
    assert meta["inputs"] == [{"name": log.name, "sha256": hashlib.sha256(log.read_bytes()).hexdigest(),
                               "seconds": meta["inputs"][0]["seconds"]}]
    assert meta["method"] == "newton" and meta["iterations"] > 0
    assert meta["cost_after_deg"] < meta["cost_before_deg"]
    assert set(meta["rms_before_deg"]) == set(meta["rms_after_deg"]) >= {"kalman", "alg1", "alg2", "alg3"}
    assert meta["verdict"].startswith("identified")
    assert meta["tiltcan_version"] and meta["date"]


def test_params_file_reports_the_cost_of_the_model_adaptive_runs(calibrated) -> None:
    """With adaptive as the primary, [meta]'s eq. 23 is that of its nonlinear model, and the
    cost after is what the parameters as written score on the log."""
    import tomllib

    from tiltcan.calibration import nonlinear
    from tiltcan.calibration.data import read_segment

    params = calibrated[("stiff-low", "none", "adaptive")]
    meta = tomllib.loads(params.read_text())["meta"]
    assert meta["cost_model"].startswith("nonlinear")
    assert [st["group"] for st in meta["stages"]][:2] == ["pendulum", "pendulum-nonlinear"]
    written = load_settings(params=params).estimation
    seg = read_segment(params.parent / "stiff-low-none.blf")
    (scored,) = nonlinear.rms_errors([seg], [nonlinear.drive(seg, written)], [written.pendulum], written.mount_offset)
    assert meta["cost_after_deg"] == pytest.approx(float(scored), rel=1e-9)
    assert meta["cost_after_deg"] < meta["cost_before_deg"]


AGREE = 1e-3  # Newton and scipy: fitted parameters and eq. 23 within 0.1 % (measured <= 0.03 %)


@pytest.mark.slow
@pytest.mark.parametrize("primary", PRIMARIES)
def test_newton_and_scipy_reach_the_same_minimum(tmp_path, primary: str) -> None:
    """Acceptance 2 on a real calibration: the same log, both methods, from the defaults; with
    adaptive, on its nonlinear refinement (measured on 3 rigs x 2 vibrations: parameters within
    1.6e-4, eq. 23 within 7e-6)."""
    from tiltcan.calibration.data import read_segment
    from tiltcan.calibration.fit import calibrate
    from tiltcan.estimation.settings import EstimationSettings

    log = _simulate(tmp_path / "hd.log", "heavy-damped", "calibration", "none", seed=1, seconds=10.0)
    seg = read_segment(log)
    start = EstimationSettings(primary=primary)
    a = calibrate([seg], start, "newton", ["pendulum"])
    b = calibrate([seg], start, "scipy", ["pendulum"])
    last = "pendulum-nonlinear" if primary == "adaptive" else "pendulum"
    assert a.stages[-1].group == b.stages[-1].group == last
    assert all(s.result.converged for s in (*a.stages, *b.stages))
    for key in KEYS:
        va, vb = getattr(a.settings.pendulum, key), getattr(b.settings.pendulum, key)
        assert abs(va / vb - 1.0) <= AGREE, key
    assert abs(a.stages[-1].after / b.stages[-1].after - 1.0) <= AGREE


@pytest.mark.slow
@pytest.mark.parametrize("rig", ["light-long"])
def test_fitting_the_kalman_noise_helps_on_fresh_runs(tmp_path, rig: str) -> None:
    """The opt-in `kalman` group is kept only when the held-out blocks of the calibration log
    improve; on light-long it must also lower the Kalman filter's TiltAngle error on runs it
    never saw (primary pinned to kalman: the group fits the Kalman filter's noises, which the
    default primary, adaptive, does not use). (Not on every rig: heavy-damped's sigmoid-idle
    gets 11 % worse, so it is not a default group; docs/estimators.md has the table.)"""
    log = _simulate(tmp_path / f"{rig}-cal.log", rig, "calibration", "idle", seed=1, seconds=10.0)
    without, with_ = tmp_path / "p.toml", tmp_path / "pk.toml"
    assert main(["calibrate", str(log), "-o", str(without), "--fit", "pendulum", "-q"]) == 0
    assert main(["calibrate", str(log), "-o", str(with_), "--fit", "pendulum,kalman", "-q"]) == 0
    assert load_settings(params=with_).estimation.kalman != load_settings(params=without).estimation.kalman
    for scenario, seed in (("sigmoid-idle", 31), ("rider-lean", 32)):
        fresh = _simulate(tmp_path / f"{rig}-{scenario}.log", rig, scenario, "idle", seed, seconds=8.0)
        a, b = _tilt_rms(tmp_path, fresh, without, "kalman"), _tilt_rms(tmp_path, fresh, with_, "kalman")
        print(f"{rig} {scenario}: TiltAngle RMS {a:.4f} -> {b:.4f} deg with the Kalman noise fitted")
        assert b < a
