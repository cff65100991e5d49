"""Cost of the estimators per input sample, in microseconds (plain script).

    .venv/bin/python benchmarks/bench_estimation.py

Three inputs at 1 kHz each with jittered timestamps (a rider-lean-like motion,
synthetic so that the benchmark does not depend on the simulator). Reports the
whole EstimatorBank per sample for each Kalman measurement, with and without
the FIR output filter and with a 250 Hz update cap, plus the pieces in isolation.
Budget: ~30 us per frame for decode + E2E + estimators + encode.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.channels import GyroChannel, PendulumChannel
from tiltcan.estimation.kalman import TiltKalman
from tiltcan.estimation.pendulum_model import PendulumModel
from tiltcan.estimation.settings import KalmanSettings, OutputFilterSettings

SECONDS = 5.0
RATE = 1000.0


def events(seed: int = 0) -> list[tuple[float, int, float, float]]:
    rng = np.random.default_rng(seed)
    n = int(SECONDS * RATE)
    out = []
    for kind in range(3):
        t = np.arange(n) / RATE + rng.uniform(0, 0.0003, n) + kind * 0.0003
        th = 20 * np.sin(2 * np.pi * 0.3 * t)
        if kind == 0:
            vals = [(float(a), float(b), 0.0) for a, b in zip(t, th + rng.normal(0, 0.05, n))]
        elif kind == 1:
            thd = 20 * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * t)
            vals = [(float(a), float(b), 0.0) for a, b in zip(t, thd + 0.4 + rng.normal(0, 0.1, n))]
        else:
            r = np.radians(th)
            vals = [(float(a), float(9.81 * math.sin(x)), float(9.81 * math.cos(x))) for a, x in zip(t, r)]
        out += [(a, kind, b, c) for a, b, c in vals]
    out.sort(key=lambda e: e[0])
    return out


def bench_bank(settings: EstimationSettings, evs, repeat: int = 3) -> float:
    best = math.inf
    for _ in range(repeat):
        bank = EstimatorBank(settings)
        on_p, on_g, on_a = bank.on_pendulum, bank.on_gyro, bank.on_accel
        t0 = time.perf_counter()
        nxt = 0.0
        for t, kind, a, b in evs:
            if kind == 0:
                on_p(t, a)
            elif kind == 1:
                on_g(t, a)
            else:
                on_a(t, a, b)
            if t >= nxt:  # the pipeline reads once per 10 ms output
                bank.estimates()
                bank.take_asin_saturated()
                nxt = t + 0.01
        best = min(best, time.perf_counter() - t0)
    return best / len(evs) * 1e6


def bench_piece(fn, evs) -> float:
    t0 = time.perf_counter()
    for e in evs:
        fn(e)
    return (time.perf_counter() - t0) / len(evs) * 1e6


def main() -> None:
    evs = events()
    base = EstimationSettings()
    print(f"EstimatorBank, 3 inputs x {RATE:.0f} Hz, us per input sample (best of 3):")
    for m in ("model", "alg2", "alg3", "pendulum", "accel"):
        s = dataclasses.replace(base, kalman=dataclasses.replace(base.kalman, measurement=m))
        print(f"  kalman.measurement={m:9s}            {bench_bank(s, evs):6.2f}")
    s = dataclasses.replace(base, kalman=dataclasses.replace(base.kalman, update_hz=250.0))
    print(f"  default, kalman.update_hz=250             {bench_bank(s, evs):6.2f}")
    s = dataclasses.replace(base, kalman=dataclasses.replace(base.kalman, engine="filterpy"))
    print(f"  default, kalman.engine=filterpy           {bench_bank(s, evs):6.2f}")
    s = dataclasses.replace(base, output_filter=OutputFilterSettings(enabled=True))
    print(f"  default + 51-tap FIR output filter        {bench_bank(s, evs):6.2f}")

    pend = [e for e in evs if e[1] == 0]
    gyro = [e for e in evs if e[1] == 1]
    print("pieces, us per sample of their own input:")
    pch = PendulumChannel(base.differentiator, base.gap_s)
    print(f"  pendulum prefilter + local quadratic      {bench_piece(lambda e: pch.push(e[0], e[2]), pend):6.2f}")
    gch = GyroChannel(base.differentiator, base.gap_s)
    print(f"  gyro prefilter + eq. 22                   {bench_piece(lambda e: gch.push(e[0], e[2]), gyro):6.2f}")
    pm = PendulumModel(base.pendulum)
    print(f"  pendulum model step                       {bench_piece(lambda e: pm.step(e[0], e[2], False), gyro):6.2f}")
    kf = TiltKalman(KalmanSettings())
    kf.on_gyro(-1.0, 0.0, True)
    print(f"  kalman gyro integration                   {bench_piece(lambda e: kf.on_gyro(e[0], e[2], False), gyro):6.2f}")
    for engine in ("floats", "filterpy"):
        kf2 = TiltKalman(KalmanSettings(update_hz=0.0, engine=engine))  # predict + update at every call
        kf2.on_gyro(-1.0, 0.0, True)
        step = bench_piece(lambda e: (kf2.on_gyro(e[0] - 1e-4, 0.0, False), kf2.on_measurement(e[0], e[2])), pend)
        print(f"  kalman predict + update, engine={engine:8s}  {step:6.2f}")


if __name__ == "__main__":
    main()
