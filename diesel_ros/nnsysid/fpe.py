"""Akaike's Final Prediction Error, with the effective-parameter form for weight decay.

Without regularisation (Akaike 1969; Ljung 1999, sec. 16.4):

    FPE = MSE (N + p) / (N - p).

With a weight-decay matrix D (criterion e'e + theta' D theta), the number of parameters is
replaced by effective numbers (Larsen and Hansen 1994, "Generalization performance of
regularized neural network models", IEEE NNSP; used in Nørgaard et al. 2000, sec. 2.5,
and NNSYSID's ``nnfpe``):

    gamma1 = tr[ R (R + D)^-1 R (R + D)^-1 ],   gamma2 = tr[ R (R + D)^-1 ],   R = J'J,
    FPE    = MSE (N + gamma1) / (N + gamma1 - 2 gamma2).

With D = 0 both gammas equal p and the two forms agree. ``gamma1`` is reported as the
effective number of parameters ``p_eff``.
"""

from __future__ import annotations

import numpy as np

from .blas import on_one_blas_thread


@on_one_blas_thread
def effective_parameters(jacobian: np.ndarray, decay: np.ndarray | float) -> tuple[float, float]:
    """``(gamma1, gamma2)`` of Larsen and Hansen for ``J`` (N x p) and weight decay D."""
    p = jacobian.shape[1]
    D = np.broadcast_to(np.asarray(decay, dtype=float), (p,))
    if not np.any(D):
        return float(p), float(p)
    R = jacobian.T @ jacobian
    # A = R (R + D)^-1, computed as the transpose of solve((R + D)^T, R^T); both symmetric.
    A = np.linalg.solve(R + np.diag(D), R).T
    return float(np.trace(A @ A)), float(np.trace(A))


def fpe(
    mse: float, n_samples: int, n_params: int, *, gamma: tuple[float, float] | None = None
) -> float:
    """Final Prediction Error of a model with training MSE ``mse`` on ``n_samples`` residuals.

    Args:
        mse: mean squared training (simulation) error.
        n_samples: number of residuals N.
        n_params: number of parameters p, used when ``gamma`` is not given.
        gamma: ``(gamma1, gamma2)`` from :func:`effective_parameters` (weight decay).

    Returns ``inf`` when the denominator is not positive (more parameters than data).
    """
    g1, g2 = (float(n_params), float(n_params)) if gamma is None else gamma
    denom = n_samples + g1 - 2.0 * g2
    if denom <= 0:
        return float("inf")
    return float(mse * (n_samples + g1) / denom)
