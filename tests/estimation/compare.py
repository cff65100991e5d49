"""Error of every estimator on the simulator's scenarios (RMS and max, deg).

    .venv/bin/python tests/estimation/compare.py [scenario ...] [--seconds S] [--seed N]

The bank is configured with the simulated rig's normalised parameters (what
calibration will give), replayed in receive-time order, and read on a 10 ms
output grid (as TiltEstimate is sent); the first second (start-up) is skipped.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from physics import run_bank  # noqa: E402

from tiltcan.estimation import EstimationSettings, EstimatorBank  # noqa: E402
from tiltcan.estimation.settings import Alg3Settings, PendulumSettings  # noqa: E402

NAMES = ("accel", "pendulum", "alg1", "alg2", "alg3", "model", "kalman", "adaptive")  # adaptive: the primary


def rig_settings(result, base: EstimationSettings | None = None, **kalman) -> EstimationSettings:
    """Settings with the rig's true normalised parameters (and l12 / g for the lever)."""
    base = base or EstimationSettings()
    p = result.rig.normalised()
    lever = result.rig.l12 / result.rig.gravity
    s = dataclasses.replace(
        base,
        pendulum=PendulumSettings(damping=p["damping"], inertia=p["inertia"], lever=lever),
        alg3=Alg3Settings(k=p["damping"], l=p["inertia"], m=lever - p["inertia"], n=0.0),
    )
    if kalman:
        s = dataclasses.replace(s, kalman=dataclasses.replace(s.kalman, **kalman))
    return s


def errors(result, settings: EstimationSettings, skip: float = 1.0, every: float = 0.01):
    bank = EstimatorBank(settings)
    t, r = run_bank(bank, result, names=NAMES, every=every)
    truth = result.truth_at(t)
    sel = t > skip
    out = {}
    for n in NAMES:
        e = r[n][sel] - truth[sel]
        out[n] = (float(np.sqrt(np.nanmean(e * e))), float(np.nanmax(np.abs(e))))
    return out, bank


def main(argv: list[str] | None = None) -> int:
    from tiltcan.sim import simulate

    ap = argparse.ArgumentParser()
    ap.add_argument("scenarios", nargs="*", default=["sigmoid", "sigmoid-idle", "sigmoid-ride", "steps-ride", "chirp", "rider-lean"])
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--measurement", action="append", help="Kalman measurement(s) to compare")
    ap.add_argument("--update-hz", type=float, action="append", help="Kalman update cap(s) to compare (default: the setting's)")
    args = ap.parse_args(argv)
    print(f"{'scenario':14s} {'kalman z':8s} {'hz':>5s} " + " ".join(f"{n:>13s}" for n in NAMES) + "   (RMS/max deg)")
    for sc in args.scenarios:
        res = simulate(sc, seconds=args.seconds, seed=args.seed)
        for m in args.measurement or ["model", "alg2"]:
            for hz in args.update_hz or [None]:
                extra = {} if hz is None else {"update_hz": hz}
                settings = rig_settings(res, measurement=m, **extra)
                e, _ = errors(res, settings)
                print(f"{sc:14s} {m:8s} {settings.kalman.update_hz:5g} "
                      + " ".join(f"{e[n][0]:6.3f}/{e[n][1]:6.3f}" for n in NAMES))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
