"""Per-input front ends: gap detection, prefilter and causal derivatives.

:class:`PendulumChannel` turns phi samples into (phi, phi_d, phi_dd) with a
local least-squares quadratic over the last ``w`` prefiltered samples;
:class:`GyroChannel` turns rate samples into (G, G_d) with eq. (22) over ``w``
prefiltered samples and real timestamps. A sample more than ``gap_s`` after the
previous one restarts the channel: nothing is differentiated across a gap.
Samples with a timestamp not after the previous one are ignored.
"""

from __future__ import annotations

import math

from tiltcan.estimation.differentiator import LocalQuadratic, Prefilter, WindowSlope
from tiltcan.estimation.settings import DifferentiatorSettings

_NAN = math.nan
_INF = math.inf


class PendulumChannel:
    __slots__ = ("_pre", "_fit", "_gap", "t", "phi", "phi_d", "phi_dd", "restarts")

    def __init__(self, diff: DifferentiatorSettings, gap_s: float) -> None:
        self._pre = Prefilter(diff.prefilter_hz, diff.prefilter_order)
        self._fit = LocalQuadratic(diff.window)
        self._gap = gap_s
        self.t = -math.inf
        self.phi = self.phi_d = self.phi_dd = _NAN
        self.restarts = 0

    def push(self, t: float, phi: float) -> bool:
        """Take one sample; False (and nothing changes) if its time is not after the last one."""
        last = self.t
        if not last < t < _INF:  # also rejects nan and inf
            return False
        if t - last > self._gap:
            if last != -math.inf:
                self.restarts += 1
            self._pre.reset()
            self._fit.reset()
        self.t = t
        self.phi = phi
        fit = self._fit
        fit.push(t, self._pre.step(t, phi))
        if fit.ready:
            self.phi_d, self.phi_dd = fit.derivatives()
        else:
            self.phi_d = self.phi_dd = _NAN
        return True


class GyroChannel:
    __slots__ = ("_pre", "_slope", "_gap", "t", "g", "g_d", "restarts", "gap")

    def __init__(self, diff: DifferentiatorSettings, gap_s: float) -> None:
        self._pre = Prefilter(diff.prefilter_hz, diff.prefilter_order)
        self._slope = WindowSlope(diff.window)
        self._gap = gap_s
        self.t = -math.inf
        self.g = self.g_d = _NAN
        self.restarts = 0
        self.gap = True  # True on the first sample and on the first after a gap

    def push(self, t: float, rate: float) -> bool:
        last = self.t
        if not last < t < _INF:
            return False
        self.gap = t - last > self._gap
        if self.gap:
            if last != -math.inf:
                self.restarts += 1
            self._pre.reset()
            self._slope.reset()
        self.t = t
        self.g = rate
        self.g_d = self._slope.push(t, self._pre.step(t, rate))  # eq. 22
        return True
