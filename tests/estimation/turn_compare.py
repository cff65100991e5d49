"""tiltcan and its peers on the vehicle scenarios, compensated and not (RMS and max error, deg).

    .venv/bin/python tests/estimation/turn_compare.py [scenario ...] [--seed N] [--seconds S]

Everyone gets the same frames' values at their receive times (pendulum, roll gyro,
accelerometer, VehicleSpeed, YawRate) and is read on a 10 ms grid against the true lean
against gravity; the first second is skipped.

* ``tiltcan``: the bank's Kalman filter (measurement: the gyro-driven pendulum model) with
  the rig's parameters, ``estimation.turn.enabled`` true / false. The tests score tiltcan itself
  on the product instead (:func:`product_errors`: the TiltAngle ``tiltcan process`` writes).
* ``kf``: the classic accelerometer + gyro 2-state Kalman filter (angle, bias; Q_angle 0.001,
  Q_bias 0.003, R 0.03 per step, predict and update at every accelerometer sample).
  Compensated: its accelerometer angle plus beta = atan(v r / g), r = YawRate / cos(angle).
  Every compensated peer takes the yaw bias as tiltcan does (its mean at standstill).
* ``madgwick``, ``mahony``: the ``ahrs`` package's filters on (GyroRate, pitch, -YawRate) and
  (0, AccelX, AccelY) in ahrs' x-forward/y-left/z-up frame, the pitch-axis rate -YawRate tan(roll)
  from their own roll (the wire has no pitch gyro). Compensated: the centripetal acceleration
  (-v r lateral, from the same v and r) taken out of the accelerometer vector in body axes.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from compare import rig_settings  # noqa: E402

from tiltcan.estimation import EstimatorBank  # noqa: E402
from tiltcan.estimation.settings import TurnSettings  # noqa: E402

G = 9.80665
VEHICLE_SCENARIOS = ("turn", "s-bend", "roundabout", "turn-braking", "turn-hang-off", "turn-slip")


def events(result) -> list[tuple[float, int, float, float]]:
    """(t, kind, a, b): 0 pendulum, 1 gyro, 2 accel, 3 speed, 4 yaw; in receive-time order."""
    ev = [(t, 0, v, 0.0) for t, v in zip(result.pendulum_t.tolist(), result.pendulum_deg.tolist())]
    ev += [(t, 1, v, 0.0) for t, v in zip(result.gyro_t.tolist(), result.gyro_dps.tolist())]
    ev += [(t, 2, x, y) for t, x, y in zip(result.accel_t.tolist(), result.accel_x.tolist(), result.accel_y.tolist())]
    ev += [(t, 3, v, 0.0) for t, v in zip(result.speed_t.tolist(), result.speed_mps.tolist())]
    ev += [(t, 4, v, 0.0) for t, v in zip(result.yaw_t.tolist(), result.yaw_dps.tolist())]
    ev.sort(key=lambda e: (e[0], e[1]))
    return ev


class StandstillYaw:
    """The peers' yaw rate, bias-corrected by the same rule as tiltcan's: the mean yaw rate
    while the wheel speed has read 0 for 0.5 s."""

    def __init__(self) -> None:
        self.v = self.yaw = math.nan
        self.still_since = math.nan
        self.total, self.n, self.bias = 0.0, 0, 0.0

    def on(self, t: float, kind: int, a: float) -> None:
        if kind == 3:
            self.v = a
            if a > 0.0:
                self.still_since, self.total, self.n = math.nan, 0.0, 0
            elif self.still_since != self.still_since:
                self.still_since = t
        elif kind == 4:
            self.yaw = a
            if self.still_since == self.still_since and t - self.still_since >= 0.5:
                self.total += a
                self.n += 1
                self.bias = self.total / self.n

    @property
    def rate(self) -> float:
        return self.yaw - self.bias


class ClassicKF:
    """The textbook accelerometer + gyro Kalman filter (angle, bias), per-step Q and R."""

    def __init__(self, compensate: bool, q_angle: float = 0.001, q_bias: float = 0.003, r: float = 0.03) -> None:
        self.compensate = compensate
        self.q_angle, self.q_bias, self.r = q_angle, q_bias, r
        self.angle = math.nan
        self.bias = 0.0
        self.P = [[0.0, 0.0], [0.0, 0.0]]
        self.t = math.nan
        self.rate = 0.0
        self.vehicle = StandstillYaw()

    def on(self, t: float, kind: int, a: float, b: float) -> None:
        if kind == 1:
            self.rate = a
        elif kind >= 3:
            self.vehicle.on(t, kind, a)
        elif kind == 2:
            z = math.degrees(math.atan2(a, b))
            if self.angle != self.angle:
                self.angle, self.t = z, t
                return
            veh = self.vehicle
            if self.compensate and veh.v == veh.v and veh.yaw == veh.yaw:
                r = math.radians(veh.rate) / max(math.cos(math.radians(self.angle)), 0.3)
                z += math.degrees(math.atan(veh.v * r / G))
            dt = t - self.t
            self.t = t
            self.angle += dt * (self.rate - self.bias)  # predict
            P = self.P
            P[0][0] += dt * (dt * P[1][1] - P[0][1] - P[1][0] + self.q_angle)
            P[0][1] -= dt * P[1][1]
            P[1][0] -= dt * P[1][1]
            P[1][1] += self.q_bias * dt
            s = P[0][0] + self.r  # update
            k0, k1 = P[0][0] / s, P[1][0] / s
            y = z - self.angle
            self.angle += k0 * y
            self.bias += k1 * y
            p00, p01 = P[0][0], P[0][1]
            P[0][0] -= k0 * p00
            P[0][1] -= k0 * p01
            P[1][0] -= k1 * p00
            P[1][1] -= k1 * p01

    def value(self) -> float:
        return self.angle


class AhrsPeer:
    """An ``ahrs`` attitude filter fed at every accelerometer sample."""

    def __init__(self, kind: str, compensate: bool) -> None:
        import ahrs.filters

        self.f = {"madgwick": ahrs.filters.Madgwick, "mahony": ahrs.filters.Mahony}[kind](frequency=1000.0)
        self.compensate = compensate
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.t = math.nan
        self.rate = 0.0
        self.vehicle = StandstillYaw()

    def roll(self) -> float:
        w, x, y, z = self.q
        return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))

    def on(self, t: float, kind: int, a: float, b: float) -> None:
        if kind == 1:
            self.rate = a
        elif kind >= 3:
            self.vehicle.on(t, kind, a)
        elif kind == 2:
            if self.t != self.t:
                self.t = t
                return
            dt = t - self.t
            self.t = t
            if dt <= 0:
                return
            self.f.Dt = dt
            roll = self.roll()
            veh = self.vehicle
            yaw = math.radians(veh.rate) if veh.yaw == veh.yaw else 0.0
            gyr = np.array([math.radians(self.rate), -yaw * math.tan(roll), -yaw])
            ax, ay = a, b
            if self.compensate and veh.v == veh.v and veh.yaw == veh.yaw:
                lat = -veh.v * yaw / max(math.cos(roll), 0.3)  # world-lateral centripetal, m/s^2
                ax, ay = ax - lat * math.cos(roll), ay + lat * math.sin(roll)
            acc = np.array([0.0, ax, ay])
            self.q = self.f.updateIMU(self.q, gyr=gyr, acc=acc)

    def value(self) -> float:
        return math.degrees(self.roll())


class TiltcanPeer:
    def __init__(self, result, compensate: bool) -> None:
        s = rig_settings(result)
        self.bank = EstimatorBank(dataclasses.replace(s, turn=TurnSettings(enabled=compensate)))
        b = self.bank
        self.sinks = (lambda t, a, _: b.on_pendulum(t, a), lambda t, a, _: b.on_gyro(t, a),
                      b.on_accel, lambda t, a, _: b.on_speed(t, a), lambda t, a, _: b.on_yaw(t, a))

    def on(self, t: float, kind: int, a: float, b: float) -> None:
        self.sinks[kind](t, a, b)

    def value(self) -> float:
        return self.bank.estimates().kalman


def run(result, peers: dict[str, object], every: float = 0.01):
    ev = events(result)
    out_t, out = [], {n: [] for n in peers}
    due = ev[0][0] + every
    for t, kind, a, b in ev:
        while due <= t:
            out_t.append(due)
            for n, p in peers.items():
                out[n].append(p.value())
            due += every
        for p in peers.values():
            p.on(t, kind, a, b)
    return np.asarray(out_t), {n: np.asarray(v) for n, v in out.items()}


def make_peers(result, ahrs_filters: bool = True) -> dict[str, object]:
    peers: dict[str, object] = {
        "tiltcan comp": TiltcanPeer(result, True), "tiltcan": TiltcanPeer(result, False),
        "kf comp": ClassicKF(True), "kf": ClassicKF(False),
    }
    if ahrs_filters:
        for k in ("madgwick", "mahony"):
            peers[f"{k} comp"] = AhrsPeer(k, True)
            peers[k] = AhrsPeer(k, False)
    return peers


def errors(result, ahrs_filters: bool = True, skip: float = 1.0, window: tuple[float, float] | None = None):
    """{peer: (rms, max)} over t > skip (or within ``window``) against the true lean."""
    peers = make_peers(result, ahrs_filters)
    t, r = run(result, peers)
    truth = result.truth_at(t)
    sel = t > skip if window is None else (t >= window[0]) & (t <= window[1])
    out = {}
    for n, v in r.items():
        e = v[sel] - truth[sel]
        out[n] = (float(np.sqrt(np.nanmean(e * e))), float(np.nanmax(np.abs(e))))
    return out, peers


def product_errors(result, folder: Path, skip: float = 1.0, window: tuple[float, float] | None = None,
                   extra: tuple[str, ...] = ()) -> tuple[float, float]:
    """(rms, max) of the TiltAngle that ``tiltcan process`` writes for ``result``'s log (default
    settings: turn compensation ``auto``; the rig's pendulum parameters, as a calibration gives
    them, and ``extra`` --set items), decoded from its output log, against the true lean."""
    from tiltcan.cli import main as cli
    from tiltcan.evaluation import decode_outputs
    from tiltcan.logs import read_frames
    from tiltcan.sim.logwriter import write_log

    log, out = folder / f"{result.scenario}.log", folder / f"{result.scenario}-out.log"
    write_log(result, log, truth=False)
    p = rig_settings(result).pendulum
    sets = [f"estimation.pendulum.{k}={getattr(p, k)!r}" for k in ("damping", "inertia", "lever")] + list(extra)
    argv = ["process", str(log), "-o", str(out), "-q"]
    for item in sets:
        argv += ["--set", item]
    if cli(argv) != 0:
        raise RuntimeError(f"tiltcan {' '.join(argv)} failed")
    a = decode_outputs(read_frames(out))[0]["TiltAngle"]
    ok = np.isfinite(a.value) & ((a.t > skip) if window is None else (a.t >= window[0]) & (a.t <= window[1]))
    e = a.value[ok] - result.truth_at(a.t[ok])
    return float(np.sqrt(np.mean(e * e))), float(np.max(np.abs(e)))


def main(argv: list[str] | None = None) -> int:
    from tiltcan.sim import simulate

    ap = argparse.ArgumentParser()
    ap.add_argument("scenarios", nargs="*", default=list(VEHICLE_SCENARIOS))
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-ahrs", action="store_true")
    args = ap.parse_args(argv)
    header = None
    for sc in args.scenarios:
        res = simulate(sc, seconds=args.seconds, seed=args.seed)
        e, _ = errors(res, not args.no_ahrs)
        if header is None:
            header = list(e)
            print(f"{'scenario':14s} " + " ".join(f"{n:>15s}" for n in header) + "   (RMS/max deg)")
        print(f"{sc:14s} " + " ".join(f"{e[n][0]:7.3f}/{e[n][1]:7.2f}" for n in header))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
