"""The optimisers on costs whose minima are known in closed form (not derived from tiltcan)."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.calibration.optimize import agree, evaluate, fd_derivatives, newton_fd, scipy_fit

# A convex quadratic 0.5 (x - c)^T A (x - c) + f0 with parameters of very different scale.
A = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]])
S = np.array([0.03, 0.006, 0.02])  # the calibration's magnitudes: damping, inertia, lever
C = np.array([0.7, -1.2, 2.0]) * S
F0 = 0.25


def quad(p: np.ndarray) -> np.ndarray | float:
    z = (np.asarray(p) - C) / S
    return 0.5 * np.einsum("...i,ij,...j->...", z, A, z) + F0


def quad_res(p: np.ndarray) -> np.ndarray:
    z = (np.asarray(p) - C) / S
    return np.concatenate([np.linalg.cholesky(A).T @ z, [np.sqrt(2 * F0)]])


def rosen(p: np.ndarray) -> np.ndarray | float:
    p = np.asarray(p, dtype=float)
    x, y = p[..., 0], p[..., 1]
    return (1.0 - x) ** 2 + 100.0 * (y - x * x) ** 2


def rosen_res(p: np.ndarray) -> np.ndarray:
    return np.array([1.0 - p[0], 10.0 * (p[1] - p[0] ** 2)])


def test_fd_derivatives_of_a_quadratic_are_exact() -> None:
    x = C + np.array([0.3, 0.1, -0.2]) * S
    dp = 1e-3 * S
    f, g, h, n = fd_derivatives(quad, x, dp)
    assert n == 1 + 3 + 6  # 1 + n + n(n+1)/2 points, eq. 25-28
    z = (x - C) / S
    # scaled variables z' = x / dp: gradient = A z (dp/S), Hessian = (dp/S) A (dp/S)
    r = dp / S
    np.testing.assert_allclose(g, r * (A @ z), rtol=1e-6)
    np.testing.assert_allclose(h, np.outer(r, r) * A, rtol=1e-5)
    assert f == pytest.approx(quad(x))


def test_fd_derivatives_step_backwards_at_the_upper_bound() -> None:
    x = np.array([1.0, 1.0])
    seen: list[np.ndarray] = []

    def cost(p: np.ndarray) -> np.ndarray:
        seen.append(np.atleast_2d(p))
        return rosen(p)

    fd_derivatives(cost, x, [1e-4, 1e-4], upper=[1.0, 1.0])
    assert np.all(np.concatenate(seen) <= 1.0)


def test_evaluate_takes_a_batch_or_loops() -> None:
    pts = np.array([[1.0, 1.0], [0.0, 0.0], [np.nan, 0.0]])
    batched = evaluate(rosen, pts)
    single_calls: list[int] = []

    def one_at_a_time(p: np.ndarray) -> float:
        if np.ndim(p) != 1:
            raise TypeError("one vector only")
        single_calls.append(1)
        return float(rosen(p))

    looped = evaluate(one_at_a_time, pts)
    np.testing.assert_array_equal(batched, [0.0, 1.0, np.inf])
    np.testing.assert_array_equal(looped, batched)
    assert len(single_calls) == 3


@pytest.mark.parametrize("method", ["newton", "scipy"])
def test_quadratic_minimum(method: str) -> None:
    p0 = np.array([0.05, 0.01, 0.0])
    if method == "newton":
        r = newton_fd(quad, p0, dp=1e-3 * S)
        assert r.iterations <= 4  # Newton is exact on a quadratic (up to FD rounding)
    else:
        r = scipy_fit(quad, p0, residuals=quad_res, dp=1e-3 * S)
    assert r.converged, r.reason
    np.testing.assert_allclose(r.x, C, atol=1e-6 * S.max())
    assert r.cost == pytest.approx(F0, abs=1e-9)
    assert not r.singular
    # condition of the scaled Hessian = that of A
    w = np.linalg.eigvalsh(A)
    assert r.condition == pytest.approx(w[-1] / w[0], rel=1e-3)


@pytest.mark.parametrize("method", ["newton", "scipy"])
def test_rosenbrock_minimum(method: str) -> None:
    p0 = np.array([-1.2, 1.0])
    if method == "newton":
        r = newton_fd(rosen, p0, dp=[1e-4, 1e-4], max_iter=200)
    else:
        r = scipy_fit(rosen, p0, residuals=rosen_res, dp=[1e-4, 1e-4])
    assert r.converged, r.reason
    np.testing.assert_allclose(r.x, [1.0, 1.0], atol=1e-4)
    assert r.cost < 1e-8


def test_bounded_minimum_sits_on_the_bound() -> None:
    # unconstrained minimum (1, 1) outside the box x <= 0.5: the constrained one is
    # x = 0.5, y = 0.25 + 1/400 ... for Rosenbrock: min over y of 100 (y - 0.25)^2 -> y = 0.25
    upper = np.array([0.5, 2.0])
    r_n = newton_fd(rosen, [-1.0, 1.5], [-2.0, -2.0], upper, dp=[1e-4, 1e-4], max_iter=200)
    r_s = scipy_fit(rosen, [-1.0, 1.5], [-2.0, -2.0], upper, residuals=rosen_res, dp=[1e-4, 1e-4])
    for r in (r_n, r_s):
        np.testing.assert_allclose(r.x, [0.5, 0.25], atol=1e-4)
        assert r.cost == pytest.approx(0.25, abs=1e-7)
    assert agree(r_n, r_s, scale=[1.0, 1.0], rtol=1e-3)


def test_indefinite_start_still_descends() -> None:
    # f = x^4/4 - x^2/2 + y^2: Hessian at the saddle x = 0.1 is indefinite (f_xx = 3x^2 - 1 < 0).
    # Plain Newton would step towards the local maximum at x = 0; minima at x = +-1, y = 0.
    def f(p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        x, y = p[..., 0], p[..., 1]
        return 0.25 * x**4 - 0.5 * x**2 + y**2

    r = newton_fd(f, [0.1, 0.5], dp=[1e-4, 1e-4], max_iter=100)
    assert r.converged, r.reason
    np.testing.assert_allclose(np.abs(r.x), [1.0, 0.0], atol=1e-4)
    assert r.cost == pytest.approx(-0.25, abs=1e-8)
    assert all(b <= a + 1e-15 for a, b in zip(r.history, r.history[1:]))  # never goes up


def test_flat_direction_is_reported_singular() -> None:
    # the cost does not depend on y: no data can identify it
    def f(p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        return (p[..., 0] - 2.0) ** 2 + 1.0

    r = newton_fd(f, [0.0, 5.0], dp=[1e-3, 1e-3])
    assert r.x[0] == pytest.approx(2.0, abs=1e-6)
    assert r.singular
    s = scipy_fit(f, [0.0, 5.0], dp=[1e-3, 1e-3])
    assert s.singular


def test_iteration_cap_is_reported() -> None:
    r = newton_fd(rosen, [-1.2, 1.0], dp=[1e-4, 1e-4], max_iter=2)
    assert not r.converged
    assert r.iterations == 2
    assert "cap" in r.reason


def test_newton_and_scipy_minimize_agree_without_residuals() -> None:
    p0 = np.array([0.0, 0.0, 0.0])
    a = newton_fd(quad, p0, dp=1e-3 * S)
    b = scipy_fit(quad, p0, dp=1e-3 * S)
    assert agree(a, b, scale=S, rtol=1e-3)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="lower bound"):
        newton_fd(quad, [0, 0, 0], [1, 1, 1], [0, 0, 0])
    with pytest.raises(ValueError, match="h must"):
        newton_fd(quad, [0, 0, 0], h=0.0)
