"""The seam where the estimator bank plugs into the batch engine.

:func:`sample_estimates` takes the accepted samples of every input (arrival order is
the file index) and the tick positions (how many frames were fed before each tick),
and returns the bank's :class:`Estimates` at every tick plus the asin flag each tick
took. Today it replays the samples through the streaming :class:`EstimatorBank`
in a tight loop over plain floats (exact by construction); the batch twins of
issue 9 replace the body, not the interface.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from tiltcan.estimation import EstimatorBank, Estimates

if TYPE_CHECKING:
    from tiltcan.estimation.settings import EstimationSettings
    from tiltcan.offline.inputs import InputStream

FIELDS = Estimates._fields
_KIND = {"pendulum": 0, "gyro": 1, "accel": 2}


def sample_estimates(settings: "EstimationSettings", streams: "dict[str, InputStream]",
                     ticks_at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(estimates [n_ticks, len(FIELDS)] float64, asin flag per tick bool)."""
    bank = EstimatorBank(settings)
    parts = []
    for name, kind in _KIND.items():
        s = streams[name]
        if name == "accel":
            a, b = s.values["AccelX"], s.values["AccelY"]
        else:
            a = s.values["PendulumAngle" if name == "pendulum" else "GyroRate"]
            b = np.zeros_like(a)
        parts.append((s.index, np.full(s.index.size, kind), s.t, a, b))
    index = np.concatenate([p[0] for p in parts])
    order = np.argsort(index, kind="stable")
    kinds = np.concatenate([p[1] for p in parts])[order].tolist()
    ts = np.concatenate([p[2] for p in parts])[order].tolist()
    va = np.concatenate([p[3] for p in parts])[order].tolist()
    vb = np.concatenate([p[4] for p in parts])[order].tolist()
    # ticks_at[j] frames fed before tick j -> events fed before tick j
    fed_before = np.searchsorted(index[order], ticks_at, side="left").tolist()
    on_p, on_g, on_a = bank.on_pendulum, bank.on_gyro, bank.on_accel
    out = []
    flags = []
    estimates, take = bank.estimates, bank.take_asin_saturated
    e = 0
    for stop in fed_before:
        while e < stop:
            k = kinds[e]
            if k == 0:
                on_p(ts[e], va[e])
            elif k == 1:
                on_g(ts[e], va[e])
            else:
                on_a(ts[e], va[e], vb[e])
            e += 1
        out.append(estimates())
        flags.append(take())
    est = np.array(out, dtype=np.float64).reshape(len(out), len(FIELDS))
    return est, np.array(flags, dtype=bool)
