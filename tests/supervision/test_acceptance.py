"""Issue 9, acceptance 3 in ``tiltcan process``: live supervision started with every
parameter 40 % off lowers TiltAngle's and Algorithm 3's error over the first minute of a
simulated ride, and does not raise it when the start parameters are right.

End to end through the CLI: ``tiltcan simulate`` writes the ride and its truth sidecar,
``tiltcan process --params`` runs it with and without supervision, the output frames are
decoded with the DBC and scored against the rig's truth (not against anything the
supervision computed)."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.cli import main
from tiltcan.evaluation import decode_outputs, load_truth
from tiltcan.logs.formats import read_frames
from tiltcan.sim import Rig

pytestmark = pytest.mark.slow

OFF = {"k": 1.4, "l": 0.6, "m": 1.4, "n": 1.0, "damping": 1.4, "inertia": 0.6, "lever": 1.4}
SEGMENT_S = 10.0


def _truth_params() -> dict[str, float]:
    rig = Rig()  # `tiltcan simulate` without --rig: its params_toml is the truth
    p = rig.normalised()
    lever = rig.l12 / rig.gravity
    return {"damping": p["damping"], "inertia": p["inertia"], "lever": lever,
            "k": p["damping"], "l": p["inertia"], "m": lever - p["inertia"], "n": 0.0}


def _params_file(path, p):
    path.write_text(
        "[estimation.pendulum]\n" + "".join(f"{n} = {p[n]!r}\n" for n in ("damping", "inertia", "lever"))
        + "[estimation.alg3]\n" + "".join(f"{n} = {p[n]!r}\n" for n in ("k", "l", "m", "n")))
    return path


@pytest.fixture(scope="module")
def ride(tmp_path_factory):
    d = tmp_path_factory.mktemp("ride")
    log = d / "ride.log"
    assert main(["simulate", "-o", str(log), "--scenario", "rider-lean", "--seconds", "60", "--seed", "3",
                 "--quiet"]) == 0
    return d, log, load_truth(d / "ride.log.truth.npz")


def _errors(ride, params, supervised):
    d, log, truth = ride
    tag = f"{'sup' if supervised else 'fixed'}-{id(params)}"
    out = d / f"{tag}.log"
    args = ["process", str(log), "-o", str(out), "-q", "--params", str(_params_file(d / f"{tag}.toml", params))]
    if supervised:
        args += ["--set", "supervision.enabled=true", "--state", str(d / f"{tag}.json")]
    assert main(args) == 0
    series, bad = decode_outputs(read_frames(out))
    assert bad == 0
    assert series["DiagLoopOverrun"].value.max() == 0
    result = {}
    for name in ("TiltAngle", "TiltAlg3"):
        s = series[name]
        e = s.value - np.interp(s.t, truth.t, truth.value)
        result[name] = np.array([np.sqrt(np.nanmean(e[(s.t >= a) & (s.t < a + SEGMENT_S)] ** 2))
                                 for a in np.arange(0.0, 60.0, SEGMENT_S)])
    return result, series


def test_40_percent_off_supervision_lowers_both_errors(ride):
    off = {k: v * OFF[k] for k, v in _truth_params().items()}
    fixed, _ = _errors(ride, off, False)
    sup, series = _errors(ride, off, True)
    print("40 % off, RMS per 10 s, fixed:", {k: np.round(v, 3) for k, v in fixed.items()})
    print("40 % off, RMS per 10 s, supervised:", {k: np.round(v, 3) for k, v in sup.items()})
    assert series["SupervisionUpdates"].value[-1] >= 1
    for name in ("TiltAngle", "TiltAlg3"):
        # the first window (10 s) runs on the start set: identical
        assert sup[name][0] == pytest.approx(fixed[name][0], rel=1e-9)
        # the last 20 s of the minute: at least 40 % lower than without supervision
        assert sup[name][-2:].mean() < 0.6 * fixed[name][-2:].mean(), name
        # and never above it in any 10 s segment
        assert np.all(sup[name] <= fixed[name] * 1.02), name


def test_right_parameters_are_not_made_worse(ride):
    right = _truth_params()
    fixed, _ = _errors(ride, right, False)
    sup, _ = _errors(ride, right, True)
    print("right, RMS per 10 s, fixed:", {k: np.round(v, 3) for k, v in fixed.items()})
    print("right, RMS per 10 s, supervised:", {k: np.round(v, 3) for k, v in sup.items()})
    for name in ("TiltAngle", "TiltAlg3"):
        assert np.all(sup[name] <= fixed[name] * 1.02), (name, sup[name], fixed[name])
