"""`tiltcan calibrate`: refusals (acceptance 4), the mounting zero, the evaluation seam."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tiltcan.calibration.data import read_segment
from tiltcan.calibration.evaluate import _run_many, _run_many_streaming
from tiltcan.cli import main
from tiltcan.config import load_settings
from tiltcan.estimation.settings import EstimationSettings
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import write_log
from tiltcan.sim.sensors import SensorSuite

ALL = ("accel", "pendulum", "alg1", "alg2", "alg3", "kalman", "model")


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    rc = main(argv)
    return rc, capsys.readouterr().err


def _refused(rc: int, err: str, out: Path, *words: str) -> None:
    assert rc != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1, err  # one clear line
    assert "Traceback" not in err
    assert lines[0].startswith("tiltcan calibrate: error:")
    for w in words:
        assert w in lines[0], lines[0]
    assert not out.exists()  # nothing written


def test_refuses_a_log_without_pot_angle(tmp_path, capsys) -> None:
    log = tmp_path / "nopot.log"
    write_log(simulate("sigmoid", 4.0, "none", 0, sensors=dataclasses.replace(SensorSuite(), pot=None)), log,
              truth=False)
    out = tmp_path / "p.toml"
    rc, err = _run(["calibrate", str(log), "-o", str(out)], capsys)
    _refused(rc, err, out, "no PotAngle", "record")


def test_refuses_a_static_log(tmp_path, capsys) -> None:
    log = tmp_path / "static.log"
    write_log(simulate("static", 6.0, "none", 0), log, truth=False)
    out = tmp_path / "p.toml"
    rc, err = _run(["calibrate", str(log), "-o", str(out)], capsys)
    _refused(rc, err, out, "static log", "chirp")


@pytest.mark.parametrize("content", [b"", b"not a can log at all\n\x00\x01\x02garbage\n" * 50])
def test_refuses_garbage(tmp_path, capsys, content: bytes) -> None:
    log = tmp_path / "garbage.log"
    log.write_bytes(content)
    out = tmp_path / "p.toml"
    rc, err = _run(["calibrate", str(log), "-o", str(out)], capsys)
    _refused(rc, err, out, "garbage.log")


def test_refuses_an_unknown_fit_group_and_a_missing_file(tmp_path, capsys) -> None:
    out = tmp_path / "p.toml"
    rc, err = _run(["calibrate", str(tmp_path / "none.log"), "-o", str(out)], capsys)
    _refused(rc, err, out, "no such file")
    log = tmp_path / "s.log"
    write_log(simulate("calibration", 4.0, "none", 0), log, truth=False)
    rc, err = _run(["calibrate", str(log), "-o", str(out), "--fit", "pendulum,gains"], capsys)
    _refused(rc, err, out, "gains")


def test_refuses_parameters_the_log_cannot_identify() -> None:
    """A constant-rate tilt: the model's steady state is psi = K theta_d exactly (theta_dd = 0,
    psi_dd = 0), so the cost does not depend on inertia or lever: the Hessian is singular."""
    from tiltcan.calibration.data import CalibrationError, Segment
    from tiltcan.calibration.fit import calibrate

    rate, k = 3.0, 0.03  # deg/s, s
    tp = np.arange(0.0, 6.0, 0.002)
    tg = np.arange(0.0, 6.0, 0.001)
    to = np.arange(0.0, 6.0, 0.01)
    theta = rate * tp
    phi = theta - k * rate  # psi = theta - phi = K theta_d (deg, since K theta_d rad/s -> rad)
    seg = Segment("ramp", "0" * 64, tp, phi, tg, np.full(tg.size, rate), np.zeros(0), np.zeros(0), np.zeros(0),
                  to, rate * to)
    with pytest.raises(CalibrationError, match="not identifiable.*record"):
        calibrate([seg], EstimationSettings(), "newton", ["pendulum"])


def test_written_file_is_accepted_by_params(tmp_path, capsys) -> None:
    log = tmp_path / "cal.asc"
    write_log(simulate("calibration", 6.0, "none", 2), log, truth=False)
    out = tmp_path / "p.toml"
    rc, err = _run(["calibrate", str(log), "-o", str(out), "--fit", "pendulum,differentiator"], capsys)
    assert rc == 0, err
    s = load_settings(params=out).estimation
    assert s.pendulum != EstimationSettings().pendulum
    assert s.alg3 == EstimationSettings().alg3  # not fitted, not written
    assert main(["process", str(log), "-o", str(tmp_path / "o.log"), "--params", str(out), "-q"]) == 0


# -- mounting zero --------------------------------------------------------------------------


def test_zero_offsets_every_output_angle(tmp_path, capsys) -> None:
    log = tmp_path / "rest.log"
    write_log(simulate("static", 8.0, "idle", 3), log, truth=False)  # at rest at 15 deg, engine idling
    out = tmp_path / "zero.toml"
    rc, err = _run(["calibrate", "--zero", str(log), "--angle", "12", "-o", str(out)], capsys)
    assert rc == 0, err
    s = load_settings(params=out).estimation
    assert s.mount_offset == pytest.approx(3.0, abs=0.1)  # the body sits at 15 deg, told 12
    seg = read_segment(log)
    plain = _run_many(seg, [EstimationSettings()], ALL)[0]
    zeroed = _run_many_streaming(seg, [s], ALL)[0]  # the streaming bank subtracts it
    ok = np.isfinite(plain)
    np.testing.assert_allclose(zeroed[ok], plain[ok] - s.mount_offset, atol=1e-9)


def test_zero_refuses_a_moving_log(tmp_path, capsys) -> None:
    log = tmp_path / "moving.log"
    write_log(simulate("sine", 8.0, "none", 0), log, truth=False)
    out = tmp_path / "zero.toml"
    rc, err = _run(["calibrate", "--zero", str(log), "-o", str(out)], capsys)
    _refused(rc, err, out, "not at rest", "gyro", "pendulum")


def test_zero_through_the_pipeline(tmp_path, capsys) -> None:
    """process with the zero file: TiltAngle and every TiltAlgorithms angle move by the offset."""
    from tiltcan.evaluation import decode_outputs
    from tiltcan.logs.formats import read_frames

    log = tmp_path / "rest.log"
    write_log(simulate("static", 6.0, "none", 4), log, truth=False)
    zero = tmp_path / "z.toml"
    zero.write_text("[estimation]\nmount_offset = 2.5\n")
    a, b = tmp_path / "a.log", tmp_path / "b.log"
    assert main(["process", str(log), "-o", str(a), "-q"]) == 0
    assert main(["process", str(log), "-o", str(b), "--params", str(zero), "-q"]) == 0
    sa, _ = decode_outputs(read_frames(a))
    sb, _ = decode_outputs(read_frames(b))
    for name in ("TiltAngle", "TiltAccel", "TiltPendulum", "TiltAlg1", "TiltAlg2", "TiltAlg3", "TiltKalman"):
        va, vb = sa[name].value, sb[name].value
        ok = np.isfinite(va) & np.isfinite(vb)
        assert ok.sum() > 100, name
        # the wire's resolution is 0.01 deg: equal after the shift within one step
        np.testing.assert_allclose(vb[ok], va[ok] - 2.5, atol=0.011, err_msg=name)


# -- the seam ---------------------------------------------------------------------------------


def test_batch_seam_equals_the_streaming_bank(tmp_path) -> None:
    log = tmp_path / "c.log"
    write_log(simulate("calibration", 4.0, "idle", 5), log, truth=False)
    seg = read_segment(log)
    settings = [EstimationSettings(),
                load_settings(overrides={"estimation.pendulum.lever": 0.02, "estimation.alg3.n": 0.01,
                                         "estimation.differentiator.window": 24,
                                         "estimation.mount_offset": -1.5}).estimation]
    a = _run_many(seg, settings, ALL)
    b = _run_many_streaming(seg, settings, ALL)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = np.isfinite(a)
    assert ok.mean() > 0.8
    np.testing.assert_allclose(a[ok], b[ok], atol=1e-9, rtol=0)


def test_a_log_without_resonance_content_is_refused(tmp_path, capsys) -> None:
    """A 0.5 Hz sine barely swings the pendulum (f_n ~2 Hz): fitted freely it lands 80-380 %
    off, with a Hessian condition (632) no worse than a good log's. Refused on excitation."""
    log = tmp_path / "sine.log"
    write_log(simulate("sine", 10.0, "none", 1), log, truth=False)
    out = tmp_path / "p.toml"
    rc, err = _run(["calibrate", str(log), "-o", str(out), "--fit", "pendulum"], capsys)
    _refused(rc, err, out, "resonance", "record")


def test_a_single_slow_step_is_flagged_weak(tmp_path, capsys) -> None:
    """One sigmoid step (0.66 s rise) puts 3 % of the rate's power near the resonance:
    written, but the verdict and a warning say so."""
    import tomllib

    log = tmp_path / "sig.log"
    write_log(simulate("sigmoid", 8.0, "none", 1), log, truth=False)
    out = tmp_path / "p.toml"
    rc, err = _run(["calibrate", str(log), "-o", str(out), "--fit", "pendulum"], capsys)
    assert rc == 0, err
    meta = tomllib.loads(out.read_text())["meta"]
    assert meta["verdict"].startswith("weakly identified")
    assert 0.01 <= meta["resonance_excitation"] < 0.05
    assert "warning: weakly identified" in err


def test_several_logs_are_fitted_together(tmp_path, capsys) -> None:
    import hashlib
    import tomllib

    logs = []
    for i, fmt in enumerate((".log", ".csv")):
        log = tmp_path / f"part{i}{fmt}"
        write_log(simulate("calibration", 5.0, "none", 10 + i), log, truth=False)
        logs.append(log)
    out = tmp_path / "p.toml"
    rc, err = _run(["calibrate", *map(str, logs), "-o", str(out), "--method", "scipy", "--fit", "pendulum"], capsys)
    assert rc == 0, err
    meta = tomllib.loads(out.read_text())["meta"]
    assert [(x["name"], x["sha256"]) for x in meta["inputs"]] == [
        (p.name, hashlib.sha256(p.read_bytes()).hexdigest()) for p in logs]
    assert meta["method"] == "scipy"
    from tiltcan.sim.rig import Rig

    rig = Rig()  # the simulator's default rig (config/rig.toml): the truth
    truth = dict(rig.normalised(), lever=rig.l12 / rig.gravity)
    fitted = load_settings(params=out).estimation.pendulum
    for key, value in truth.items():
        assert abs(getattr(fitted, key) / value - 1.0) < 0.05, key


def test_params_file_that_cannot_be_created_is_one_error(tmp_path, monkeypatch) -> None:
    """A folder the user may not write (EACCES from mkstemp; root here, so it is injected)."""
    import tempfile

    from tiltcan.calibration.paramsfile import write_params
    from tiltcan.errors import TiltcanError

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(TiltcanError, match=r"params file .*p\.toml: cannot write: Permission denied"):
        write_params(tmp_path / "p.toml", {"estimation": {"mount_offset": 1.0}})
    assert list(tmp_path.iterdir()) == []


def test_a_missing_output_folder_is_refused_before_reading(tmp_path, capsys, monkeypatch) -> None:
    import tiltcan.calibration.data as data

    def never(*args, **kwargs):
        raise AssertionError("read a log although the params file cannot be written")

    monkeypatch.setattr(data, "read_segment", never)
    out = tmp_path / "no" / "p.toml"
    assert main(["calibrate", str(tmp_path / "x.log"), "-o", str(out), "-q"]) == 1
    assert main(["calibrate", "--zero", str(tmp_path / "x.log"), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(f"folder {out.parent} does not exist" in line for line in err)
