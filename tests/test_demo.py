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


def test_live_demo_runs_the_daemon_and_monitor_headless_and_leaves_everything(tmp_path, capsys):
    """`make demo`'s run, headless (no TTY, as in CI): real time through the real daemon loop."""
    import json

    out = tmp_path / "live"
    assert main(["demo", "--live", "--seconds", "4", "-o", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "2. live" in shown and "tiltcan=running" in shown  # the monitor's plain lines, one a second
    assert "\x1b[" not in shown
    for name in ("sim.log", "sim.log.truth.npz", "bus.log", "tiltcan.log", "daemon.log", "evaluation.txt",
                 "evaluation.json", "commands.txt", "demo.png", "figures/errors.png",
                 "figures/estimator-TiltAngle.png"):
        # what the run showed, evaluated and logged, should a file be missing (a CI run on
        # 2026-12-16 had no estimator-TiltAngle.png, once in many: a TiltAngle with no value?)
        assert (out / name).is_file() and (out / name).stat().st_size > 0, (name, _tails(out, shown))
    commands = (out / "commands.txt").read_text()
    assert "canplayer -I" in commands and "-m cantools decode" in commands
    # the live outputs, scored independently of the demo's own table, beat the raw pendulum
    series, bad = decode_outputs(read_frames(out / "tiltcan.log"))
    rms = {s.signal: s.rms for s in score(series, load_truth(out / "sim.log.truth.npz"))}
    assert bad == 0
    assert rms["TiltAngle"] < rms["TiltPendulum"] / 2
    assert json.loads((out / "evaluation.json").read_text())["scores"][0]["signal"] == "TiltAngle"
    # inputs and outputs in one bus log, in the simulated time base (starts at >= 0)
    ids = {m.arbitration_id for m in read_frames(out / "bus.log")}
    assert {0x100, 0x101, 0x102, 0x200, 0x220} <= ids
    assert min(m.timestamp for m in read_frames(out / "tiltcan.log")) >= 0.0


def _tails(out, shown: str) -> str:
    def tail(path, n: int = 1500) -> str:
        return path.read_text(errors="replace")[-n:] if path.is_file() else f"({path.name}: none)"
    return f"--- shown\n{shown[-2500:]}\n--- evaluation.txt\n{tail(out / 'evaluation.txt')}\n--- daemon.log\n{tail(out / 'daemon.log')}"
