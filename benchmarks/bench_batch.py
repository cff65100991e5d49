"""Batch twins against the streaming bank on a 10 s log of three sensors at 1 kHz.

    .venv/bin/python benchmarks/bench_batch.py [--seconds S] [--repeat N]

The log is the simulator's ``bench`` scenario (rider lean, ride vibration, every
sensor at 1 kHz; 30,000 estimator events in 10 s). Timed, median of ``--repeat``
runs (min in brackets; the machine is shared, so medians):

* the streaming ``EstimatorBank`` fed event by event (the live/process path);
* ``run_batch``: a fresh ``BatchBank`` (acceptance, differentiators, plan) + every value;
* a cost evaluation as calibration runs it, on a bank already built: the model+Kalman
  path after a change of damping (``names=("kalman", "model")``), Algorithm 3 after a
  change of K (closed form on cached derivatives), Algorithm 1-2 after a change of damping;
* ``run_many`` on 10 parameter sets (per set);
* a change of the differentiators' window (they are recomputed).

It also checks that batch and stream agree (max |difference| over every event and value).
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable

import numpy as np

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.batch import ACCEL, GYRO, PENDULUM, VALUES, BatchBank, BatchInputs, run_batch, with_params
from tiltcan.sim import simulate


def timed(fn: Callable[[int], object], repeat: int) -> tuple[float, float]:
    """(median, min) of the process's CPU time per call, s: on a shared host the wall clock
    also counts the time other processes held the cores (``WALL`` collects it for the footer)."""
    ts = []
    for i in range(repeat):
        w0 = time.perf_counter()
        t0 = time.process_time()
        fn(i)
        ts.append(time.process_time() - t0)
        WALL.append((time.perf_counter() - w0, ts[-1]))
    return statistics.median(ts), min(ts)


WALL: list[tuple[float, float]] = []


def stream(settings: EstimationSettings, inputs: BatchInputs, read: bool = False) -> dict[str, np.ndarray]:
    bank = EstimatorBank(settings)
    on_p, on_g, on_a = bank.on_pendulum, bank.on_gyro, bank.on_accel
    pt, pv = inputs.pendulum_t.tolist(), inputs.pendulum_deg.tolist()
    gt, gv = inputs.gyro_t.tolist(), inputs.gyro_dps.tolist()
    at, ax, ay = inputs.accel_t.tolist(), inputs.accel_x.tolist(), inputs.accel_y.tolist()
    out: list[object] = []
    for k, i in zip(inputs.kind.tolist(), inputs.index.tolist()):
        if k == PENDULUM:
            on_p(pt[i], pv[i])
        elif k == GYRO:
            on_g(gt[i], gv[i])
        elif k == ACCEL:
            on_a(at[i], ax[i], ay[i])
        if read:
            out.append(bank.estimates())
    return {n: np.array([getattr(e, n) for e in out]) for n in VALUES} if read else {}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    r = simulate("bench", seconds=args.seconds, seed=0)
    inputs = BatchInputs.from_arrays((r.pendulum_t, r.pendulum_deg), (r.gyro_t, r.gyro_dps),
                                     (r.accel_t, r.accel_x, r.accel_y))
    s = EstimationSettings()
    print(f"log: {args.seconds:g} s, {inputs.n_events} events (pendulum, gyro, accel at 1 kHz); "
          f"CPU time of this process, median [min] of {args.repeat} runs, ms")

    ref = stream(s, inputs, read=True)
    res = run_batch(s, inputs)
    err = max(float(np.nanmax(np.abs(ref[n] - res[n]))) for n in VALUES)
    same_nan = all(np.array_equal(np.isnan(ref[n]), np.isnan(res[n])) for n in VALUES)
    print(f"agreement: max |batch - stream| over every event and value {err:.2e} deg, nan pattern "
          f"{'identical' if same_nan else 'DIFFERENT'}")

    st, st_min = timed(lambda i: stream(s, inputs), max(3, args.repeat // 2))
    print(f"  streaming EstimatorBank, all events                 {st * 1e3:8.1f} [{st_min * 1e3:.1f}]")
    fresh, fresh_min = timed(lambda i: run_batch(s, inputs), args.repeat)
    print(f"  run_batch: fresh BatchBank + every value            {fresh * 1e3:8.1f} [{fresh_min * 1e3:.1f}]"
          f"   {st / fresh:5.1f}x the stream")
    bank = BatchBank(inputs)
    bank.run(s)
    rows = [
        ("model+Kalman after a damping change", lambda i: bank.run(with_params(s, damping=0.02 + 1e-5 * (i + 1)),
                                                                   names=("kalman", "model"))),
        ("whole bank after a damping change", lambda i: bank.run(with_params(s, damping=0.03 + 1e-5 * (i + 1)))),
        ("Algorithm 3 after a change of K", lambda i: bank.run(with_params(s, k=0.02 + 1e-5 * (i + 1)),
                                                               names=("alg3",))),
        ("Algorithms 1+2 after a damping change", lambda i: bank.run(with_params(s, damping=0.04 + 1e-5 * i),
                                                                     names=("alg1", "alg2"))),
        ("whole bank after a prefilter change", lambda i: bank.run(with_params(s, prefilter_hz=7.0 + 0.01 * i))),
        ("whole bank after a window change", lambda i: bank.run(with_params(s, window=20 + i))),
    ]
    for label, fn in rows:
        med, low = timed(fn, args.repeat)
        print(f"  {label:52s}{med * 1e3:8.2f} [{low * 1e3:.2f}]   {st / med:6.1f}x")
    many = lambda i: bank.run_many([with_params(s, damping=0.05 + 1e-5 * i + 1e-6 * j) for j in range(10)],
                                   names=("kalman", "model"))
    med, low = timed(many, max(3, args.repeat // 2))
    print(f"  {'run_many, 10 model+Kalman sets, per set':52s}{med * 100:8.2f} [{low * 100:.2f}]"
          f"   {st / (med / 10):6.1f}x")
    wall = sum(w for w, _ in WALL)
    cpu = sum(c for _, c in WALL)
    print(f"(wall clock over the timed runs {wall:.2f} s for {cpu:.2f} s of CPU: "
          f"{'a busy host' if wall > 1.3 * cpu else 'a quiet host'})")


if __name__ == "__main__":
    main()
