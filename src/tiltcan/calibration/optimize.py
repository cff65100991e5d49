"""Bounded minimisers for calibration and supervision: the paper's finite-difference
Newton iteration (eq. 24-28), safeguarded, and a scipy.optimize cross-check.

Both take a cost ``F(P)`` that accepts one parameter vector (shape ``(n,)`` ->
float) or a batch (shape ``(m, n)`` -> ``(m,)``): every finite-difference
stencil and every line-search trial is handed over as one batch, so a batch
estimator evaluates them in one pass. A cost that only takes one vector works
too (:func:`evaluate` falls back to a loop).

The paper's iteration (eq. 24) is ``P_n = P_{n-1} - h F'(P) F''(P)^-1`` with the
gradient of eq. 25 and the Hessian of eq. 26-28 from the points ``P``,
``P + dp e_j`` and ``P + dp e_j + dp e_k`` (1 + n + n(n+1)/2 evaluations). Two
corrections to the printed formulas:

* eq. 26 writes ``F''_jk = (F(P + dP_jk) - F(P)) / dp^2``; a second difference
  needs ``F(P + dP_jk) - F(P + dP_j) - F(P + dP_k) + F(P)`` (the same points);
* eq. 25's forward difference is biased by ``dp F''_jj / 2``; the diagonal points
  ``P + 2 dp e_j`` give the second-order form ``(-3 F_0 + 4 F_j - F_jj) / (2 dp)``.

Safeguards a real optimiser needs (none are in the paper), all in the variables
scaled by ``dp`` so that parameters of different magnitude weigh alike:

* **indefinite Hessian**: eigenvalue shift (Levenberg-Marquardt damping),
  ``H + mu I`` with ``mu`` at least ``-lambda_min + 1e-8 lambda_max``; ``mu``
  grows tenfold on every rejected step and shrinks on accepted ones, so the step
  turns into a short gradient step when the quadratic model is poor;
* **step limiting**: a trust radius on the scaled step; it halves on rejection and
  doubles when the cost fell by at least 3/4 of the model's prediction;
* **bounds**: steps are projected onto ``[lower, upper]``; a variable on a bound whose
  gradient points out is held there (projected Newton); stencils step backwards
  from an upper bound so no cost is evaluated outside the box;
* **accept/reject**: the full step and three shorter ones (1, 1/2, 1/4, 1/8) are
  evaluated in one batch; the best is accepted if it lowers the cost, otherwise
  the step is rejected and the radius and damping change as above;
* **convergence**: an accepted step that changes the cost by less than ``tol`` relative
  or moves less than ``xtol`` (scaled), or a scaled projected gradient below ``gtol``
  (relative to max(1, |F|)); **iteration cap**
  ``max_iter``; the reason is reported.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Cost = Callable[[NDArray[np.float64]], "float | NDArray[np.float64]"]
Residuals = Callable[[NDArray[np.float64]], NDArray[np.float64]]
# ask/tell: yields batches of points (m, n), is sent their costs (m,), returns its result
Steps = Generator[NDArray[np.float64], NDArray[np.float64], Any]

SINGULAR_CONDITION = 1e10  # a scaled Hessian with cond above this is treated as singular


@dataclass(frozen=True)
class OptimResult:
    """The outcome of a minimisation. ``hessian`` is the finite-difference Hessian at
    ``x`` in the variables scaled by ``dp``; ``condition`` its condition number
    (inf when not positive definite), the observability figure the calibration uses."""

    x: NDArray[np.float64]
    cost: float
    initial_cost: float
    iterations: int
    evaluations: int
    converged: bool
    reason: str
    method: str
    hessian: NDArray[np.float64]
    condition: float
    history: tuple[float, ...] = field(default=())

    @property
    def singular(self) -> bool:
        """True when the cost is (nearly) flat along some direction at ``x``."""
        return not (self.condition < SINGULAR_CONDITION)


def evaluate(cost: Cost, points: ArrayLike) -> NDArray[np.float64]:
    """The cost at every row of ``points`` (shape (m, n)), in one batch call when the cost
    takes a batch, else row by row. Non-finite values become +inf (a rejected point)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    out: NDArray[np.float64] | None = None
    if pts.shape[0] > 1:
        try:
            got = np.asarray(cost(pts), dtype=float)
        except (TypeError, ValueError, IndexError):
            got = None
        if got is not None and got.shape == (pts.shape[0],):
            out = got
    if out is None:
        out = np.array([float(np.asarray(cost(p), dtype=float).reshape(())) for p in pts])
    return np.where(np.isfinite(out), out, np.inf)


def _as_bounds(p0: ArrayLike, lower: ArrayLike | None, upper: ArrayLike | None) -> tuple[NDArray, NDArray, NDArray]:
    x = np.asarray(p0, dtype=float).ravel().copy()
    n = x.size
    lo = np.full(n, -np.inf) if lower is None else np.broadcast_to(np.asarray(lower, dtype=float), (n,)).copy()
    hi = np.full(n, np.inf) if upper is None else np.broadcast_to(np.asarray(upper, dtype=float), (n,)).copy()
    if np.any(lo > hi):
        raise ValueError("optimize: a lower bound is above its upper bound")
    if not np.all(np.isfinite(x)):
        raise ValueError("optimize: the start point is not finite")
    return np.clip(x, lo, hi), lo, hi


def _default_dp(x: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    span = np.where(np.isfinite(hi - lo), hi - lo, np.inf)
    dp = np.maximum(1e-3 * np.abs(x), 1e-6)
    return np.minimum(dp, 0.25 * span)


def _stencil(x: NDArray, d: NDArray) -> tuple[NDArray, list[tuple[int, int]]]:
    """Points of eq. 25-28 with signed steps ``d``: P, P + d_j e_j, P + d_j e_j + d_k e_k (j <= k)."""
    n = x.size
    pairs = [(j, k) for j in range(n) for k in range(j, n)]
    pts = np.empty((1 + n + len(pairs), n))
    pts[0] = x
    for j in range(n):
        pts[1 + j] = x
        pts[1 + j, j] += d[j]
    for i, (j, k) in enumerate(pairs):
        p = pts[1 + n + i]
        p[:] = x
        p[j] += d[j]
        p[k] += d[k]  # eq. 28: dP_jk = dP_j + dP_k (j = k steps twice)
    return pts, pairs


def fd_derivatives(
    cost: Cost, x: ArrayLike, dp: ArrayLike, lower: ArrayLike | None = None, upper: ArrayLike | None = None
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], int]:
    """F(x), its gradient and Hessian in variables scaled by ``dp`` (z = x / dp), by eq. 25-28
    corrected (module docstring), from one batch of 1 + n + n(n+1)/2 points.

    A variable within ``2 dp`` of its upper bound steps backwards. Returns (F, g, H, evaluations).
    """
    return drive(fd_steps(x, dp, upper), cost)


def fd_steps(x: ArrayLike, dp: ArrayLike, upper: ArrayLike | None = None) -> Steps:
    """:func:`fd_derivatives` as an ask/tell generator: yields the stencil's points, is sent their costs."""
    xv = np.asarray(x, dtype=float).ravel()
    n = xv.size
    step = np.broadcast_to(np.asarray(dp, dtype=float), (n,))
    hi = np.full(n, np.inf) if upper is None else np.broadcast_to(np.asarray(upper, dtype=float), (n,))
    sign = np.where(xv + 2.0 * step > hi, -1.0, 1.0)
    pts, pairs = _stencil(xv, sign * step)
    f = yield pts
    f0, fj = f[0], f[1 : 1 + n]
    fjk = {pair: f[1 + n + i] for i, pair in enumerate(pairs)}
    g = np.empty(n)
    hess = np.empty((n, n))
    for j in range(n):
        fjj = fjk[(j, j)]
        g[j] = sign[j] * (-3.0 * f0 + 4.0 * fj[j] - fjj) / 2.0  # eq. 25, second order, per unit z
        hess[j, j] = fjj - 2.0 * fj[j] + f0  # eq. 26, j = k
        for k in range(j + 1, n):
            hess[j, k] = hess[k, j] = sign[j] * sign[k] * (fjk[(j, k)] - fj[j] - fj[k] + f0)  # eq. 26-28
    return float(f0), g, hess, len(pts)


def drive(steps: Steps, cost: Cost) -> Any:
    """Runs an ask/tell generator to its end, each batch of points evaluated by ``cost``
    (:func:`evaluate`); returns the generator's result."""
    try:
        points = next(steps)
        while True:
            points = steps.send(evaluate(cost, points))
    except StopIteration as stop:
        return stop.value


def _condition(hess: NDArray) -> float:
    if not np.all(np.isfinite(hess)):
        return float("inf")
    w = np.linalg.eigvalsh(hess)
    if w[0] <= 0.0:
        return float("inf")
    return float(w[-1] / w[0])


def _damped_step(g: NDArray, hess: NDArray, mu: float, free: NDArray) -> tuple[NDArray, float]:
    """Solve (H + mu I) s = -g on the free variables with mu raised until H + mu I is
    positive definite (eigenvalue shift). Returns the scaled step and the mu used."""
    s = np.zeros_like(g)
    idx = np.flatnonzero(free)
    if idx.size == 0:
        return s, mu
    hf = hess[np.ix_(idx, idx)]
    w, v = np.linalg.eigh(hf)
    floor = 1e-8 * max(abs(w[-1]), 1e-300)
    mu = max(mu, floor - w[0], 0.0)
    s[idx] = -(v @ ((v.T @ g[idx]) / (w + mu)))
    return s, mu


def newton_fd(
    cost: Cost,
    p0: ArrayLike,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    *,
    h: float = 1.0,
    dp: ArrayLike | None = None,
    max_iter: int = 50,
    tol: float = 1e-9,
    xtol: float = 1e-3,
    gtol: float = 1e-10,
    radius: float = 1e3,
    max_radius: float = 1e6,
) -> OptimResult:
    """Minimise ``cost`` over the box ``[lower, upper]`` from ``p0`` by the paper's
    finite-difference Newton iteration (eq. 24-28) with the safeguards of the module
    docstring.

    ``h`` is eq. 24's step factor (1 = full Newton step); ``dp`` eq. 25-28's increment,
    per parameter (default 1e-3 |p0|, at least 1e-6); the iteration works in ``z = x / dp``,
    so ``radius`` (the initial trust radius) and ``xtol`` are in units of ``dp``.
    """
    return drive(newton_steps(p0, lower, upper, h=h, dp=dp, max_iter=max_iter, tol=tol, xtol=xtol,
                              gtol=gtol, radius=radius, max_radius=max_radius), cost)


def newton_steps(
    p0: ArrayLike,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    *,
    h: float = 1.0,
    dp: ArrayLike | None = None,
    max_iter: int = 50,
    tol: float = 1e-9,
    xtol: float = 1e-3,
    gtol: float = 1e-10,
    radius: float = 1e3,
    max_radius: float = 1e6,
) -> Steps:
    """:func:`newton_fd` as an ask/tell generator: it yields each batch of points (shape
    (m, n)) whose costs it needs and is sent them (shape (m,), non-finite as +inf, as
    :func:`evaluate` gives); its return value (``StopIteration.value``) is the
    :class:`OptimResult`. The caller decides when each batch is evaluated (live
    supervision spreads them over the output ticks), never what is computed.
    """
    if not (0.0 < h <= 1.0):
        raise ValueError(f"optimize: h must be in (0, 1], got {h!r}")
    if max_iter < 1:
        raise ValueError("optimize: max_iter must be >= 1")
    x, lo, hi = _as_bounds(p0, lower, upper)
    scale = _default_dp(x, lo, hi) if dp is None else np.broadcast_to(np.asarray(dp, dtype=float), x.shape).copy()
    if np.any(~(scale > 0.0)):
        raise ValueError("optimize: every dp must be > 0")
    mu = 0.0
    evals = 0
    f, g, hess, k = yield from fd_steps(x, scale, hi)
    evals += k
    f_init = f
    history = [f]
    reason, converged, it = "iteration cap reached", False, 0
    if not np.isfinite(f):
        return OptimResult(x, f, f_init, 0, evals, False, "cost is not finite at the start point",
                           "newton", hess, float("inf"), tuple(history))
    for it in range(1, max_iter + 1):
        at_lo = (x <= lo) & (g > 0.0)
        at_hi = (x >= hi) & (g < 0.0)
        free = ~(at_lo | at_hi)
        gp = np.where(free, g, 0.0)
        if float(np.max(np.abs(gp), initial=0.0)) <= gtol * max(1.0, abs(f)):
            reason, converged = "projected gradient below gtol", True
            break
        s, mu = _damped_step(g, hess, mu, free)
        s *= h  # eq. 24
        norm = float(np.linalg.norm(s))
        if norm > radius:
            s *= radius / norm
        model_drop = -(g @ s + 0.5 * s @ hess @ s)  # the quadratic model's predicted decrease
        if model_drop <= tol * abs(f):
            reason, converged = "predicted decrease below tol", True
            break
        trials = np.array([np.clip(x + a * s * scale, lo, hi) for a in (1.0, 0.5, 0.25, 0.125)])
        ft = yield trials
        evals += len(trials)
        best = int(np.argmin(ft))
        if not ft[best] < f:
            if ft[best] - f <= tol * abs(f):
                reason, converged = "flat within tol: no step lowers the cost", True
                break
            mu = max(10.0 * mu, 1e-6 * float(np.max(np.abs(np.diag(hess)), initial=1.0)))
            radius *= 0.5
            history.append(f)
            if radius < 1e-9:
                reason, converged = "no step lowers the cost (trust radius collapsed)", True
                break
            continue
        x_new = trials[best]
        dz = (x_new - x) / scale
        predicted = -(g @ dz + 0.5 * dz @ hess @ dz)
        actual = f - ft[best]
        if best == 0 and predicted > 0.0 and actual >= 0.75 * predicted:
            radius = min(2.0 * max(radius, float(np.linalg.norm(dz))), max_radius)
            mu *= 0.1
        elif best > 0:
            radius = max(float(np.linalg.norm(dz)), 1e-9)
        f_old = f
        x = x_new
        f, g, hess, k = yield from fd_steps(x, scale, hi)
        evals += k
        history.append(f)
        if abs(f_old - f) <= tol * abs(f) or float(np.linalg.norm(dz)) <= xtol:
            reason, converged = "cost or step converged", True
            break
    return OptimResult(x, f, f_init, it, evals, converged, reason, "newton", hess, _condition(hess), tuple(history))


def scipy_fit(
    cost: Cost,
    p0: ArrayLike,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    *,
    residuals: Residuals | None = None,
    dp: ArrayLike | None = None,
    max_iter: int = 200,
    tol: float = 1e-12,
) -> OptimResult:
    """The cross-check: scipy.optimize on the same problem, same result type.

    With ``residuals`` (r(P) such that cost = RMS(r)): ``least_squares`` (trust-region
    reflective, bounds, ``x_scale = dp``). Without: ``minimize`` with L-BFGS-B in the
    variables scaled by ``dp``. ``hessian``/``condition`` are the finite-difference ones of
    :func:`fd_derivatives` at the result, so both methods report the same figure.
    """
    from scipy.optimize import least_squares, minimize

    x0, lo, hi = _as_bounds(p0, lower, upper)
    scale = _default_dp(x0, lo, hi) if dp is None else np.broadcast_to(np.asarray(dp, dtype=float), x0.shape).copy()
    f_init = float(evaluate(cost, x0)[0])
    count = [0]
    if residuals is not None:
        def r(p: NDArray) -> NDArray:
            count[0] += 1
            return np.asarray(residuals(p), dtype=float)

        sol = least_squares(r, x0, bounds=(lo, hi), x_scale=scale, method="trf",
                            ftol=tol, xtol=tol, gtol=tol, max_nfev=max_iter * (x0.size + 1))
        x, it, ok, msg = sol.x, int(sol.nfev), bool(sol.success), str(sol.message)
        method = "scipy.least_squares"
    else:
        def fz(z: NDArray) -> float:
            count[0] += 1
            return float(evaluate(cost, z * scale)[0])

        sol = minimize(fz, x0 / scale, method="L-BFGS-B", bounds=list(zip(lo / scale, hi / scale)),
                       options={"maxiter": max_iter, "ftol": tol, "gtol": 1e-12})
        x, it, ok, msg = np.clip(sol.x * scale, lo, hi), int(sol.nit), bool(sol.success), str(sol.message)
        method = "scipy.minimize"
    f, _, hess, k = fd_derivatives(cost, x, scale, lo, hi)
    return OptimResult(np.asarray(x, dtype=float), f, f_init, it, count[0] + k + 1, ok, msg, method,
                       hess, _condition(hess), (f_init, f))


def agree(a: OptimResult, b: OptimResult, scale: Sequence[float] | NDArray, rtol: float = 0.01) -> bool:
    """True when two results reach the same minimum: costs within ``rtol`` relative and every
    parameter within ``rtol`` of ``scale`` (typically |x| or the bounds' span)."""
    sc = np.asarray(scale, dtype=float)
    cost_ok = abs(a.cost - b.cost) <= rtol * max(abs(a.cost), abs(b.cost), 1e-12)
    return bool(cost_ok and np.all(np.abs(a.x - b.x) <= rtol * sc))
