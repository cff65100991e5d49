"""Issue 9, acceptance 5: does the paper's ordering (Figs. 8, 10, 12) hold after calibration?

Ordering claimed: Algorithm 2 < Algorithm 1 < raw pendulum < accelerometer (RMS error),
with engine-idle vibration. For each rig: calibrate on a 10 s `calibration` log with idle
vibration, then score every estimator against the simulator's truth on fresh scenarios
(idle vibration, other seeds), with and without the paper's 20 Hz FIR output filter.
Prints a markdown table. Run:
    .venv/bin/python benchmarks/paper_ordering.py [--rigs default,heavy-damped,...]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RIGS = ROOT / "tests" / "calibration" / "rigs"
SCENARIOS = ("sigmoid-idle", "steps", "sine", "chirp", "rider-lean")
NAMES = ("alg2", "alg1", "pendulum", "accel", "alg3", "kalman")


def main(argv: list[str] | None = None) -> int:
    from tiltcan.calibration.data import Segment, read_segment
    from tiltcan.calibration.evaluate import rms_errors
    from tiltcan.calibration.fit import calibrate
    from tiltcan.estimation.settings import EstimationSettings, OutputFilterSettings
    from tiltcan.sim import load_rig, simulate
    from tiltcan.sim.logwriter import write_log
    from tiltcan.sim.rig import Rig

    ap = argparse.ArgumentParser()
    ap.add_argument("--rigs", default="default,heavy-damped,light-long,stiff-low")
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args(argv)
    print("| rig | scenario | FIR | Alg2 | Alg1 | pendulum | accel | Alg3 | Kalman | ordering |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.rigs.split(","):
            rig = Rig() if name == "default" else load_rig(RIGS / f"{name}.toml")
            log = Path(tmp) / f"{name}-cal.log"
            write_log(simulate("calibration", 10.0, "idle", 1, rig), log, truth=False)
            cal = calibrate([read_segment(log)], EstimationSettings(), "newton").settings
            for sc in SCENARIOS:
                r = simulate(sc, args.seconds, "idle", 21, rig)
                flog = Path(tmp) / f"{name}-{sc}.log"
                write_log(r, flog, truth=False)
                seg = read_segment(flog)
                # score against the truth at the pot's sample times (100 Hz)
                ref = dataclasses.replace(seg, pot=r.truth_at(seg.pot_t))
                for fir in (False, True):
                    s = dataclasses.replace(cal, output_filter=OutputFilterSettings(enabled=fir))
                    rms = dict(zip(NAMES, rms_errors([ref], [s], NAMES)[0]))
                    chain = [rms["alg2"], rms["alg1"], rms["pendulum"], rms["accel"]]
                    holds = all(a < b for a, b in zip(chain, chain[1:]))
                    broken = [f"{x}>{y}" for (x, a), (y, b) in zip(
                        zip(("Alg2", "Alg1", "pend"), chain), zip(("Alg1", "pend", "accel"), chain[1:])) if a >= b]
                    cells = " | ".join(f"{rms[n]:.3f}" for n in NAMES)
                    print(f"| {name} | {sc} | {'20 Hz' if fir else 'off'} | {cells} | "
                          f"{'holds' if holds else 'no: ' + ', '.join(broken)} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
