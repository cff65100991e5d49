"""Turn compensation in the batch engine: the apparent vertical per sample, ahead of the estimators.

The compensator (:class:`~tiltcan.estimation.turn.TurnCompensation`) depends on its own inputs
only -- VehicleSpeed, YawRate, the accelerometer's |f| and the encoder angle for its lean
estimate (estimation/turn.py) -- never on an estimator's output. So one pass over those
samples, in the order the bank gets them, gives beta and LP(beta) at every pendulum sample and
beta at every accelerometer sample; the estimators' twins then add them where the bank adds
them (``BatchBank.turn``). The pass runs the streaming object itself, so its values are the
stream's to the last bit.

State across chunks of a log: the :class:`TurnCompensation` object (``TurnTrace.state``; None
until ``auto`` has seen a vehicle sample) is everything the pass carries; hand it to the next
chunk's :func:`turn_pass` as ``state``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tiltcan.estimation.batch.inputs import accepted
from tiltcan.estimation.turn import TurnCompensation

if TYPE_CHECKING:
    from tiltcan.estimation.settings import EstimationSettings
    from tiltcan.offline.inputs import InputStream

try:  # compiled at install (hatch_build.py); where it is not, the object's methods per sample
    from tiltcan.offline._turn_kernel import run_turn
except ImportError:
    run_turn = None

_P, _A, _V, _R = 0, 1, 2, 3  # pendulum, accel, speed, yaw (the kernel's codes)


@dataclass
class TurnTrace:
    """What the bank's compensator gives, per used pendulum sample (``beta`` .. ``stiffness``),
    per used accelerometer sample (``a_beta``), and per event of the pass (``at``: its file
    index; ``made``, ``active``, ``speed``: the compensator's state after it)."""

    beta: np.ndarray  # deg (0 while inactive or before the compensator exists)
    beta_lp: np.ndarray  # deg, V6
    beta_rad: np.ndarray
    stiffness: np.ndarray
    a_beta: np.ndarray  # deg
    at: np.ndarray
    made: np.ndarray
    active: np.ndarray
    speed: np.ndarray  # the last speed received, m/s (nan: none)
    counts: dict[str, int]
    state: TurnCompensation | None
    made_before: bool = False  # the compensator existed before the first event (true, or a carried state)
    speed_before: float = np.nan  # and its last speed then

    def after(self, fed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(made, active, speed) with the frames before each of ``fed`` (file positions) taken."""
        k = np.searchsorted(self.at, fed, side="left") - 1
        ok = k >= 0
        kk = np.maximum(k, 0)
        before = self.made_before
        speed0 = self.speed_before
        if not self.at.size:
            return np.full(fed.size, before), np.zeros(fed.size, bool), np.full(fed.size, speed0)
        made = np.where(ok, self.made[kk], before)
        return made, ok & self.active[kk], np.where(ok, self.speed[kk], speed0)


def turn_pass(settings: "EstimationSettings", streams: "dict[str, InputStream]", stop: int,
              state: TurnCompensation | None = None, fast: bool = True) -> TurnTrace | None:
    """The bank's compensator over the frames before file position ``stop``; None when it
    never exists (``enabled`` false, or ``auto`` and no speed or yaw frame). ``fast``: the
    compiled loop where it is built (False: the object's methods per sample; the same bits)."""
    turn_settings = settings.turn
    speed, yaw = streams["speed"], streams["yaw"]
    if not turn_settings.on or (state is None and turn_settings.auto and not (speed.t.size or yaw.t.size)):
        return None
    p, a = streams["pendulum"], streams["accel"]
    phi = p.values["PendulumAngle"]
    ax, ay = a.values["AccelX"], a.values["AccelY"]
    pm = accepted(p.t, np.isfinite(phi))  # the bank's acceptance (BatchInputs.masks)
    am = accepted(a.t, np.isfinite(ax) & np.isfinite(ay))
    parts = [(p.index[pm], _P, p.t[pm], phi[pm], None), (a.index[am], _A, a.t[am], ax[am], ay[am]),
             (speed.index, _V, speed.t, speed.values["VehicleSpeed"], None),
             (yaw.index, _R, yaw.t, yaw.values["YawRate"], None)]
    index = np.concatenate([x[0] for x in parts])
    order = np.argsort(index, kind="stable")
    at = index[order]
    n = int(np.searchsorted(at, stop, side="left"))
    order, at = order[:n], at[:n]
    kind = np.concatenate([np.full(x[0].size, x[1], dtype=np.int8) for x in parts])[order]
    ts = np.ascontiguousarray(np.concatenate([x[2] for x in parts])[order], dtype=np.float64)
    xs = np.ascontiguousarray(np.concatenate([x[3] for x in parts])[order], dtype=np.float64)
    ys = np.ascontiguousarray(np.concatenate([x[4] if x[4] is not None else np.zeros(x[0].size)
                                             for x in parts])[order], dtype=np.float64)
    n_p, n_a = int(pm.sum()), int(am.sum())
    bp, blp, brad, bst, a_beta = np.zeros(n_p), np.zeros(n_p), np.zeros(n_p), np.ones(n_p), np.zeros(n_a)
    active, last_v = np.zeros(n, dtype=np.uint8), np.full(n, np.nan)
    turn = state
    made_before = state is not None or not turn_settings.auto
    speed_before = state.speed if state is not None else np.nan
    first = 0
    if turn is None:
        if turn_settings.auto:  # before the first vehicle sample the bank has no compensator
            vehicle = np.flatnonzero(kind >= _V)
            first = int(vehicle[0]) if vehicle.size else n
        if first < n:
            turn = TurnCompensation(turn_settings, settings.pendulum)
    made = np.arange(n) >= first if turn is not None else np.zeros(n, dtype=bool)
    if turn is not None:
        head = kind[:first]
        ip, ia = int(np.count_nonzero(head == _P)), int(np.count_nonzero(head == _A))
        run = run_turn if run_turn is not None and fast else _run_turn
        run(turn, kind[first:], ts[first:], xs[first:], ys[first:], bp, blp, brad, bst, a_beta,
            active[first:], last_v[first:], ip, ia)
    return TurnTrace(bp, blp, brad, bst, a_beta, at, made, active.astype(bool), last_v,
                     dict(turn.counts) if turn is not None else {}, turn, made_before, speed_before)


def _run_turn(turn: TurnCompensation, kind: np.ndarray, ts: np.ndarray, xs: np.ndarray, ys: np.ndarray,
              bp: np.ndarray, blp: np.ndarray, brad: np.ndarray, bst: np.ndarray, a_beta: np.ndarray,
              active: np.ndarray, last_v: np.ndarray, ip: int, ia: int) -> None:
    """``_turn_kernel.run_turn`` with the object's own methods (the reference; no compiled module)."""
    adv, on_a, on_v, on_r = turn.advance, turn.on_accel, turn.on_speed, turn.on_yaw
    for e, (k, t, x, y) in enumerate(zip(kind.tolist(), ts.tolist(), xs.tolist(), ys.tolist())):
        if k == _P:  # EstimatorBank.on_pendulum
            adv(t, x)
            bp[ip], blp[ip], brad[ip], bst[ip] = turn.beta, turn.beta_lp, turn.beta_rad, turn.stiffness
            ip += 1
        elif k == _A:  # EstimatorBank.on_accel
            on_a(t, x, y)
            a_beta[ia] = turn.beta
            ia += 1
        elif k == _V:
            on_v(t, x)
        else:
            on_r(t, x)
        active[e], last_v[e] = turn.active, turn.speed
