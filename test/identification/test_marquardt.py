"""Levenberg-Marquardt on small problems with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from diesel_ros.identification import marquardt


class _Exponential:
    """yhat = a exp(b x): a classic nonlinear least-squares problem."""

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        self.x, self.y = x, y

    def residuals(self, theta):
        yhat = theta[0] * np.exp(theta[1] * self.x)
        return self.y - yhat, yhat

    def jacobian(self, theta, cache):
        e = np.exp(theta[1] * self.x)
        return np.column_stack([e, theta[0] * self.x * e])


def test_finds_the_exact_minimum():
    x = np.linspace(0, 1, 50)
    problem = _Exponential(x, 2.0 * np.exp(-1.3 * x))
    r = marquardt(problem, np.array([1.0, 0.0]), max_iter=100)
    np.testing.assert_allclose(r.theta, [2.0, -1.3], rtol=1e-6)
    assert r.stop_reason in ("gradient", "relative_decrease", "damping")
    assert all(b <= a for a, b in zip(r.history, r.history[1:], strict=False))


def test_weight_decay_shrinks_and_max_iter_bounds_the_work():
    x = np.linspace(0, 1, 50)
    problem = _Exponential(x, 2.0 * np.exp(-1.3 * x))
    r = marquardt(problem, np.array([1.0, 0.0]), max_iter=3)
    assert r.n_iter == 3 and r.stop_reason == "max_iter"
    free = marquardt(problem, np.array([1.0, 0.0]), max_iter=200)
    decayed = marquardt(problem, np.array([1.0, 0.0]), max_iter=200, decay=5.0)
    assert np.linalg.norm(decayed.theta) < np.linalg.norm(free.theta)
    assert decayed.criterion > 0


def test_non_finite_start_is_refused():
    x = np.linspace(0, 1, 10)
    problem = _Exponential(x, np.full(10, np.nan))
    with pytest.raises(FloatingPointError):
        marquardt(problem, np.array([1.0, 0.0]))
