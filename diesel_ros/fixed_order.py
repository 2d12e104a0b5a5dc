"""Small linear algebra in a fixed order of operations, without BLAS or LAPACK.

Why: OpenBLAS picks a kernel for the CPU it runs on (Haswell, SandyBridge, Prescott, ...)
and each kernel rounds dot products and solves differently in the last bits (fused
multiply-adds or not, another summation order). The closed loop amplifies such bits: a
neural controller learning at a large eta_Op, started from weights one ulp apart, ends
on another trajectory, so a figure measured on one machine did not reproduce on another
(a transient error 4x apart between kernels). The products on the closed loop's path
(the identified model's one-step prediction and gradient, NN_U's initial fit) therefore
use these functions: element-wise products and numpy's own reductions, whose order is
fixed by numpy, not by the BLAS library it is linked to. They are for the small sizes
of one sample (tens of elements); batch work (training) keeps BLAS.
"""

from __future__ import annotations

import numpy as np

__all__ = ["dot", "gram", "matvec", "solve", "vecmat"]


def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``a . b`` of two vectors."""
    return float(np.add.reduce(np.multiply(a, b)))


def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A x`` for a matrix ``A`` (m x n) and a vector ``x`` (n)."""
    out: np.ndarray = np.add.reduce(np.multiply(A, x), axis=1)
    return out


def vecmat(v: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``v A`` (that is ``A^T v``) for a vector ``v`` (m) and a matrix ``A`` (m x n)."""
    out: np.ndarray = np.add.reduce(np.multiply(A, v[:, None]), axis=0)
    return out


def gram(F: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(F^T F, F^T y)`` of a tall matrix ``F`` (N x p) and a vector ``y`` (N).

    ``np.einsum`` without ``optimize`` runs numpy's own loops, never BLAS.
    """
    return np.einsum("ki,kj->ij", F, F), np.einsum("ki,k->i", F, y)


def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A^-1 b`` by Gaussian elimination with partial pivoting (a small square ``A``).

    Raises:
        np.linalg.LinAlgError: ``A`` is not square, or singular to working precision.
    """
    M = np.array(A, dtype=float)
    x = np.array(b, dtype=float)
    n = M.shape[0]
    if M.shape != (n, n) or x.shape != (n,):
        raise np.linalg.LinAlgError(f"solve needs a square matrix and a matching vector, "
                                    f"got {M.shape} and {x.shape}")
    scale = float(np.max(np.abs(M))) if n else 0.0
    for j in range(n):
        p = j + int(np.argmax(np.abs(M[j:, j])))
        if not abs(M[p, j]) > n * np.finfo(float).eps * scale:
            raise np.linalg.LinAlgError("singular matrix")
        if p != j:
            M[[j, p]] = M[[p, j]]
            x[[j, p]] = x[[p, j]]
        factors = M[j + 1:, j] / M[j, j]
        M[j + 1:, j:] -= np.multiply.outer(factors, M[j, j:])
        x[j + 1:] -= factors * x[j]
    for j in range(n - 1, -1, -1):
        x[j] = (x[j] - dot(M[j, j + 1:], x[j + 1:])) / M[j, j]
    return x
