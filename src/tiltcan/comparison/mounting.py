"""The 3-D mounting errors on TiltAngle, through ``tiltcan process`` (docs/estimators.md, issue 24).

    .venv/bin/python -m tiltcan.comparison.mounting [--seed 0] [--workdir DIR]

Each error is simulated (``tiltcan simulate --hinge-yaw / --gyro-tilt / --pitch-per-decel``), the
log processed with the vehicle inputs on (``--set estimation.turn.enabled=true``) and the rig's
true pendulum parameters (``--params``), and ``tiltcan evaluate`` scores TiltAngle against the
truth from 1 s. Compensated rows: the hinge's yaw from ``tiltcan calibrate --hinge`` on another
log of stops (seed + 100), fed back with ``--set estimation.mounting.hinge_yaw=...``; the gyro's
yaw cross-talk identified online (``identify_crosstalk=true``; off by default) against without. The last
line is the cross-talk the input stage identified on the turns log (replayed through the bank).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import re
import tempfile
from pathlib import Path

from tiltcan.cli import main as tiltcan

# the vehicle inputs on; primary kalman: the adaptive primary does not take the turn compensation yet
# (its TiltAngle is ~10 deg off in the 18.8 deg turn), so the mounting errors are measured on kalman
TURN_ON = ["--set", "estimation.turn.enabled=true", "--set", "estimation.primary=kalman"]
ROWS = (  # (error, scenario, simulate options, process options, label)
    ("none", "stops", [], [], "-"),
    ("none", "turns", [], [], "-"),
    ("none", "turn-braking", [], [], "-"),
    ("hinge yaw 2 deg", "stops", ["--hinge-yaw", "2"], ["--set", "estimation.mounting.hinge_yaw=0"], "off"),
    ("hinge yaw 2 deg", "stops", ["--hinge-yaw", "2"], ["HINGE"], "calibrate --hinge"),
    ("gyro tilt 1 deg", "turns", ["--gyro-tilt", "1"], ["--set", "estimation.mounting.identify_crosstalk=false"],
     "off"),
    ("gyro tilt 1 deg", "turns", ["--gyro-tilt", "1"], ["--set", "estimation.mounting.identify_crosstalk=true"],
     "identified online"),
    ("dive 2 deg at 3 m/s^2", "turn-braking", ["--pitch-per-decel", "0.667"], [], "none (not compensated)"),
)


def _quiet(argv: list[str]) -> str:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = tiltcan(argv)
    if rc != 0:
        raise RuntimeError(f"tiltcan {' '.join(argv)}: exit {rc}: {err.getvalue().strip()}")
    return out.getvalue() + err.getvalue()


def _score(work: Path, scenario: str, sim: list[str], proc: list[str], seed: int, params: Path,
           hinge: float | None) -> tuple[float, float]:
    tag = re.sub(r"[^a-z0-9]+", "-", f"{scenario}{''.join(sim)}").strip("-")
    log = work / f"{tag}-s{seed}.log"
    if not log.exists():
        _quiet(["simulate", "--scenario", scenario, "--seed", str(seed), "-o", str(log), "--quiet", *sim])
    opts = [o for o in proc if o != "HINGE"]
    if "HINGE" in proc:
        opts += ["--set", f"estimation.mounting.hinge_yaw={hinge}"]
    out = work / f"{tag}-{len(opts)}-out.log"
    _quiet(["process", str(log), "-o", str(out), "-q", "--params", str(params), *TURN_ON, *opts])
    text = _quiet(["evaluate", str(out), "--truth", f"{log}.truth.npz", "--json", "-q"])
    scores, _ = json.JSONDecoder().raw_decode(text[text.index("{"):])
    row = next(s for s in scores["scores"] if s["signal"] == "TiltAngle")
    return row["rms"], row["max_abs"]


def crosstalk(seed: int) -> tuple[float, float]:
    """(c identified by the input stage on the turns log with a 1 deg gyro tilt, sin 1 deg)."""
    import dataclasses

    from tiltcan.comparison.run import replay
    from tiltcan.estimation import EstimationSettings, EstimatorBank
    from tiltcan.sim import Rig, simulate

    rig = Rig(gyro_tilt_deg=1.0)
    result = simulate("turns", seed=seed, rig=rig)
    n = rig.normalised()
    s = EstimationSettings()
    s = dataclasses.replace(s, turn=dataclasses.replace(s.turn, enabled=True), pendulum=dataclasses.replace(
        s.pendulum, damping=n["damping"], inertia=n["inertia"], lever=rig.l12 / rig.gravity))
    bank = EstimatorBank(s)
    # the vehicle inputs first in time order with the rest: replay() feeds pendulum, gyro, accel;
    # speed and yaw are interleaved here by their receive times
    vehicle = sorted([(t, 0, v) for t, v in zip(result.speed_t, result.speed_mps)]
                     + [(t, 1, v) for t, v in zip(result.yaw_t, result.yaw_dps)])
    feed = iter(vehicle)
    nxt = next(feed, None)
    on_p, on_g = bank.on_pendulum, bank.on_gyro

    def advance(t: float) -> None:
        nonlocal nxt
        while nxt is not None and nxt[0] <= t:
            (bank.on_speed if nxt[1] == 0 else bank.on_yaw)(nxt[0], nxt[2])
            nxt = next(feed, None)

    bank.on_pendulum = lambda t, v: (advance(t), on_p(t, v))[1]  # type: ignore[method-assign]
    bank.on_gyro = lambda t, v: (advance(t), on_g(t, v))[1]  # type: ignore[method-assign]
    replay(bank, result, ())
    assert bank.mounting is not None
    return bank.mounting.crosstalk, math.sin(math.radians(1.0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workdir", type=Path, help="keep the logs here (default: a temporary folder)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        work = args.workdir or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        from tiltcan.sim import Rig

        params = work / "rig-a.toml"
        params.write_text(Rig().params_toml())
        stops = work / f"hinge-cal-s{args.seed + 100}.log"
        _quiet(["simulate", "--scenario", "stops", "--seed", str(args.seed + 100), "-o", str(stops), "--quiet",
                "--hinge-yaw", "2", "--no-truth"])
        cal = work / "hinge.toml"
        _quiet(["calibrate", "--hinge", str(stops), "-o", str(cal), "--params", str(params), "-q"])
        hinge = float(re.search(r"hinge_yaw = ([-0-9.e]+)", cal.read_text()).group(1))  # type: ignore[union-attr]
        print(f"tiltcan calibrate --hinge (2 deg simulated, seed {args.seed + 100}): {hinge:+.3f} deg\n")
        print("| error | scenario | compensation | TiltAngle RMS / max, deg |\n|---|---|---|---|")
        for error, scenario, sim, proc, label in ROWS:
            rms, peak = _score(work, scenario, sim, proc, args.seed, params, hinge)
            print(f"| {error} | {scenario} | {label} | {rms:.3f} / {peak:.3f} |")
        c, true = crosstalk(args.seed)
        print(f"\nyaw cross-talk identified on turns (seed {args.seed}): c {c:.5f} (sin 1 deg {true:.5f}); "
              f"residual at the turn's yaw gyro 18.1 deg/s: {abs(c - true) * 18.08:.4f} deg/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
