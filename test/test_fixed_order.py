"""The BLAS-free products of the closed loop's path agree with numpy's BLAS ones.

Their point (the same bits on every OpenBLAS kernel) is checked by hand, in one-off
shells with OPENBLAS_CORETYPE set (docs/COMPARE.md, "Numerics and reproducibility"):
tests never set it. Here: that they compute the right thing, and fail loudly.
"""

from __future__ import annotations

import numpy as np
import pytest

from diesel_ros.fixed_order import dot, gram, matvec, solve, vecmat


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


@pytest.mark.parametrize("n", [1, 3, 8, 11, 129])
def test_products_match_blas(rng: np.random.Generator, n: int) -> None:
    A, x, v = rng.normal(size=(5, n)), rng.normal(size=n), rng.normal(size=5)
    assert dot(x, x) == pytest.approx(float(x @ x), rel=1e-13)
    np.testing.assert_allclose(matvec(A, x), A @ x, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(vecmat(v, A), v @ A, rtol=1e-12, atol=1e-13)
    F, y = rng.normal(size=(400, n)), rng.normal(size=400)
    G, r = gram(F, y)
    np.testing.assert_allclose(G, F.T @ F, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(r, F.T @ y, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("n", [1, 2, 4, 11])
def test_solve_matches_lapack(rng: np.random.Generator, n: int) -> None:
    A = rng.normal(size=(n, n)) + n * np.eye(n)
    b = rng.normal(size=n)
    np.testing.assert_allclose(solve(A, b), np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)


def test_solve_pivots_past_a_zero_diagonal() -> None:
    A = np.array([[0.0, 2.0], [3.0, 1.0]])
    np.testing.assert_allclose(solve(A, np.array([4.0, 5.0])), [1.0, 2.0])


def test_solve_leaves_its_arguments_alone(rng: np.random.Generator) -> None:
    A, b = rng.normal(size=(3, 3)) + 3 * np.eye(3), rng.normal(size=3)
    A0, b0 = A.copy(), b.copy()
    solve(A, b)
    assert np.array_equal(A, A0) and np.array_equal(b, b0)


@pytest.mark.parametrize("A, b", [
    (np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2)),  # singular
    (np.zeros((2, 2)), np.ones(2)),
    (np.ones((2, 3)), np.ones(2)),  # not square
    (np.eye(2), np.ones(3)),  # mismatched
])
def test_solve_refuses_what_it_cannot_solve(A: np.ndarray, b: np.ndarray) -> None:
    with pytest.raises(np.linalg.LinAlgError):
        solve(A, b)


def test_the_same_bits_twice(rng: np.random.Generator) -> None:
    """No threads, no run-time dispatch: a repeat gives the same bits."""
    A, x = rng.normal(size=(10, 7)), rng.normal(size=7)
    assert np.array_equal(matvec(A, x), matvec(A.copy(), x.copy()))
