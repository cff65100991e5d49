"""`tiltcan evaluate`'s numbers against a computation by hand (acceptance 3), the input-log path, figures."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.cli.ttyrun import piped, tiltcan
from tiltcan.cli import main
from tiltcan.evaluation import Series
from tiltcan.logs import FrameWriter
from tiltcan.evaluation.plots import cycles, is_sweep
from tiltcan.wire import Codec

SNA = math.nan


def _write_outputs(path, rows):
    """TiltEstimate frames at (t, angle); nan is sent as SNA, as tiltcan does."""
    codec = Codec()
    with FrameWriter(path, channel="vcan0") as w:
        for i, (t, angle) in enumerate(rows):
            w.write(codec.encode("TiltEstimate", {"TiltAngle": angle, "TiltRate": 0.0, "TiltStatus": 0}, t,
                                 counter=i % 15))


def test_rms_max_mean_coverage_match_a_hand_computation_with_sna_gaps(tmp_path, capsys):
    # truth: theta = 2 t deg, sampled every 0.5 s (linear, so interpolation between samples is exact)
    t_truth = np.arange(0.0, 5.01, 0.5)
    np.savez(tmp_path / "truth.npz", t=t_truth, theta_deg=2.0 * t_truth)
    # outputs every 0.25 s from 1.0 s: truth + error; two SNA frames in the middle
    errors = [0.5, -0.5, 1.0, SNA, SNA, 2.0, -1.0, 0.25]
    times = [1.0 + 0.25 * k for k in range(len(errors))]
    _write_outputs(tmp_path / "out.log", [(t, 2.0 * t + e) for t, e in zip(times, errors)])

    assert main(["evaluate", str(tmp_path / "out.log"), "--truth", str(tmp_path / "truth.npz"),
                 "--settle", "0", "--json"]) == 0
    got = {s["signal"]: s for s in json.loads(capsys.readouterr().out)["scores"]}["TiltAngle"]
    # by hand: the six numbers that are not SNA
    squares = 0.25 + 0.25 + 1.0 + 4.0 + 1.0 + 0.0625          # = 6.5625
    assert got["samples"] == 6
    assert got["rms"] == pytest.approx(math.sqrt(6.5625 / 6), abs=1e-3)   # 1.04583
    assert squares == 6.5625
    assert got["max_abs"] == pytest.approx(2.0, abs=1e-3)
    assert got["mean"] == pytest.approx((0.5 - 0.5 + 1.0 + 2.0 - 1.0 + 0.25) / 6, abs=1e-3)  # 0.375
    assert got["coverage"] == pytest.approx(6 / 8)

    # the settling time drops the frames before 1.5 s (truth starts at 0): errors 0.5, -0.5 go
    assert main(["evaluate", str(tmp_path / "out.log"), "--truth", str(tmp_path / "truth.npz"),
                 "--settle", "1.5", "--json"]) == 0
    got = {s["signal"]: s for s in json.loads(capsys.readouterr().out)["scores"]}["TiltAngle"]
    assert got["samples"] == 4
    assert got["rms"] == pytest.approx(math.sqrt((1.0 + 4.0 + 1.0 + 0.0625) / 4), abs=1e-3)
    assert got["coverage"] == pytest.approx(4 / 6)


def test_an_input_log_is_processed_first_and_its_truth_found_beside_it(tmp_path):
    sim = tmp_path / "sim.log"
    assert piped(tiltcan("simulate", "--scenario", "sigmoid", "--seconds", "4", "-o", str(sim))).returncode == 0
    assert piped(tiltcan("process", str(sim), "-o", str(tmp_path / "out.log"))).returncode == 0
    direct = piped(tiltcan("evaluate", str(sim), "--json"))
    two_step = piped(tiltcan("evaluate", str(tmp_path / "out.log"), "--truth", f"{sim}.truth.npz", "--json"))
    assert direct.returncode == 0 and two_step.returncode == 0, direct.stderr + two_step.stderr
    a, b = json.loads(direct.stdout)["scores"], json.loads(two_step.stdout)["scores"]
    assert [s["signal"] for s in a] == [s["signal"] for s in b] and len(a) >= 5
    for x, y in zip(a, b):  # the log stores microsecond timestamps: equal to float noise
        assert x["samples"] == y["samples"]
        assert x["rms"] == pytest.approx(y["rms"], rel=1e-9) and x["max_abs"] == pytest.approx(y["max_abs"], rel=1e-9)
    # an output log without a reference: one line, exit 2 or 1, no traceback
    r = piped(tiltcan("evaluate", str(tmp_path / "out.log")))
    assert r.returncode != 0 and "give --truth" in r.stderr and "Traceback" not in r.stderr


def test_figures_png_and_svg(tmp_path):
    sim = tmp_path / "sim.log"
    assert piped(tiltcan("simulate", "--scenario", "sigmoid", "--seconds", "3", "-o", str(sim))).returncode == 0
    r = piped(tiltcan("evaluate", str(sim), "--plot", str(tmp_path / "fig"), "--svg"))
    assert r.returncode == 0, r.stderr
    names = {p.name for p in (tmp_path / "fig").iterdir()}
    for stem in ("errors", "estimator-TiltAngle", "estimator-TiltKalman", "estimator-TiltPendulum"):
        assert {f"{stem}.png", f"{stem}.svg"} <= names
    assert "error-vs-frequency.png" not in names  # a step is no sweep
    png = (tmp_path / "fig" / "errors.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_cycle_frequencies_of_a_sweep_from_its_crossings():
    # 1 Hz for 4 s, then 3 Hz for 4 s (phase-continuous): cycles of exactly 1 s and 1/3 s
    t = np.arange(0.0, 8.0, 0.0005)
    phase = np.where(t < 4.0, 2 * np.pi * t, 2 * np.pi * (4.0 + 3.0 * (t - 4.0)))
    ref = Series(t, 5.0 * np.sin(phase - 0.3))
    _, f = cycles(ref, 0.0)
    assert np.allclose(f[:3], 1.0, rtol=1e-3) and np.allclose(f[-8:], 3.0, rtol=1e-3)
    assert is_sweep(ref, 0.0)
    assert not is_sweep(Series(t, 5.0 * np.sin(2 * np.pi * t)), 0.0)  # one frequency
