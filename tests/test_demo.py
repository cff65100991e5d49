"""``tiltcan demo`` (what ``make demo`` runs) does real work and shows it."""

from __future__ import annotations

from tiltcan.cli import main
from tiltcan.config import load_settings
from tiltcan.evaluation import decode_outputs, load_truth, score
from tiltcan.logs import read_frames


def test_demo_simulates_processes_and_beats_the_raw_pendulum(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--seconds", "5", "-o", str(out)]) == 0
    shown = capsys.readouterr().out
    for step in ("1. simulated", "2. processed", "3. error against the simulated truth", "TiltEstimate("):
        assert step in shown
    for name in ("sim.log", "sim.log.truth.npz", "tiltcan.log", "rig-params.toml", "demo.png"):
        assert (out / name).stat().st_size > 0, name
    load_settings(params=out / "rig-params.toml")  # the params file it writes is valid
    series, bad = decode_outputs(read_frames(out / "tiltcan.log"))
    rms = {s.signal: s.rms for s in score(series, load_truth(out / "sim.log.truth.npz"))}
    assert bad == 0
    assert rms["TiltAngle"] < rms["TiltPendulum"] / 4 < rms["TiltAccel"] / 20
