"""Newton vs scipy on the scenario library (issue 9, acceptance 2): which is more robust?

For each test rig x scenario x vibration: simulate 10 s, fit the pendulum group with both
methods from the shipped defaults, and report the fitted parameters' error against the
rig file, the final cost, iterations, evaluations and time. Run:
    .venv/bin/python benchmarks/compare_calibrate.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RIGS = ROOT / "tests" / "calibration" / "rigs"


def main(argv: list[str] | None = None) -> int:
    from tiltcan.calibration.data import CalibrationError, read_segment
    from tiltcan.calibration.fit import calibrate
    from tiltcan.estimation.settings import EstimationSettings
    from tiltcan.sim import load_rig, simulate
    from tiltcan.sim.logwriter import write_log

    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="one rig, two scenarios")
    args = ap.parse_args(argv)
    rigs = sorted(RIGS.glob("*.toml"))[:1] if args.quick else sorted(RIGS.glob("*.toml"))
    scenarios = ["calibration", "sigmoid"] if args.quick else ["calibration", "sigmoid", "steps", "chirp", "sine"]
    print(f"{'rig':<13} {'scenario':<12} {'vib':<5} {'method':<7} {'max |err| %':>11} {'RMS deg':>9} "
          f"{'iter':>4} {'evals':>5} {'s':>5} {'cond':>8}  stop")
    agree: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for rp in rigs:
            rig = load_rig(rp)
            n = rig.normalised()
            truth = np.array([n["damping"], n["inertia"], rig.l12 / rig.gravity])
            for sc in scenarios:
                for vib in ("none", "idle"):
                    log = Path(tmp) / f"{rp.stem}-{sc}-{vib}.log"
                    write_log(simulate(sc, 10.0, vib, 1, rig), log, truth=False)
                    seg = read_segment(log)
                    xs = {}
                    for method in ("newton", "scipy"):
                        t0 = time.perf_counter()
                        try:
                            cal = calibrate([seg], EstimationSettings(), method, ["pendulum"])
                        except CalibrationError as exc:
                            print(f"{rp.stem:<13} {sc:<12} {vib:<5} {method:<7} refused: {str(exc)[:60]}")
                            continue
                        dt = time.perf_counter() - t0
                        st = cal.stages[0]
                        p = cal.settings.pendulum
                        x = np.array([p.damping, p.inertia, p.lever])
                        xs[method] = (x, st.after)
                        err = float(np.max(np.abs(x / truth - 1.0)) * 100)
                        print(f"{rp.stem:<13} {sc:<12} {vib:<5} {method:<7} {err:11.2f} {st.after:9.4f} "
                              f"{st.result.iterations:4d} {st.evaluations:5d} {dt:5.1f} {st.result.condition:8.3g}  {st.result.reason}")
                    if len(xs) == 2:
                        (xa, fa), (xb, fb) = xs["newton"], xs["scipy"]
                        agree.append(float(np.max(np.abs(xa / xb - 1.0))))
                        print(f"{'':<13} {'':<12} {'':<5} agree: params {agree[-1] * 100:.3f} %, "
                              f"RMS {abs(fa - fb) / max(fa, fb) * 100:.3f} %")
                    sys.stdout.flush()
    if agree:
        print(f"Newton vs scipy: largest parameter difference {max(agree) * 100:.3f} % over {len(agree)} fits")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
